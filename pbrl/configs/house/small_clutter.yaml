# @package env.house
# The small houses with clutter on their receptacle tops (docs/houses.md); pair with
# env.objectives.object_exploration_objects=all (every object counts, the release's rule).
preset: small_clutter
split: train
change_every: 10
