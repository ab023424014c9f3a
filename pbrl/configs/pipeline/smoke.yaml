# @package _global_
# Seconds: every stage on the smoke settings (CI runs this end to end).
train:
  experiment: smoke_grid
  overrides: []
  parallel: auto         # a distillation plan's specialists side by side (tests add one)
  distill: {}            # none here (tests add one: +train.distill.objectnav={...})
eval:
  episodes: 2            # more than the transfer replays, as in the full pipeline
  plots: []
  overrides: []
transfer:
  episodes: 1
  plots: []
  overrides: []
record:
  episodes: 2
  overrides: []
infer:
  queries: 2
  group_size: 1
  pool_size: 4
  active: false
  overrides: []
