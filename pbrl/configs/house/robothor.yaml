# @package env.house
# Apartment-sized RoboTHOR-like houses: 3-5 rooms, 12 target categories, 60 train / 15 val.
preset: robothor
split: train
change_every: 10
