# @package _global_
# cpu_quick for FleeNav (train.yaml loads <experiment>_<task>.yaml here when it exists, after the
# experiment): FleeNav keeps the 1.5x scales without a schedule. With ObjectNav's 4.5x scales its
# house-prioritised row explored until T (success 0.48 against 0.65 uniform; docs/training.md).
# A per-objective critic whose advantage columns are normalised before w weighs them: promptability
# 2, 3, 3, 3, 3 of 3 over seeds 0-4 against the scalar critic's 2, 2, 2 over seeds 0-2 (safety
# d 0.32-1.34 against 0.23-0.44), flight l/lmax 0.74-0.81 against 0.85-0.90 (docs/training.md,
# "Time efficiency's column was dropped").
model:
  critic: per_objective
algo:
  objective_advantage_norm: true
  objective_scales:      # with objective_advantage_norm they weigh the critic's loss only (the columns are normalised)
    time_efficiency: 6.75
    house_exploration: 3.0
    safety: 0.75
  objective_scale_schedule: []
