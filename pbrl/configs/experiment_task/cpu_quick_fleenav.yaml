# @package _global_
# cpu_quick for FleeNav (train.yaml loads <experiment>_<task>.yaml here when it exists, after the
# experiment): FleeNav keeps the 1.5x scales without a schedule. With ObjectNav's 4.5x scales its
# house-prioritised row explored until T (success 0.48 against 0.65 uniform; docs/training.md).
algo:
  objective_scales:
    time_efficiency: 6.75
    house_exploration: 3.0
    safety: 0.75
  objective_scale_schedule: []
