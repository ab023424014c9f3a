# @package env.house
# Procedural ProcTHOR-like houses: 1-8 rooms, 16 target categories, 10k train seeds.
preset: procthor
split: train
change_every: 10         # episodes per house before the scene is rebuilt with a new one
