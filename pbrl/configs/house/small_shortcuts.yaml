# @package env.house
# The small houses with a narrow door near a corner beside each door (docs/houses.md): short cuts
# past the walls, where the safety term fires, beside the doors in the open.
preset: small_shortcuts
split: train
change_every: 10
