# @package env.house
# 1-3 rooms: quick CPU experiments and tests.
preset: small
split: train
change_every: 10
