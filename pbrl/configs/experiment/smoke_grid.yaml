# @package _global_
# Seconds, for CI: the smoke preset on the render-free grid backend (4 envs in one process), as
# cpu_quick trains; the demo's smoke pipeline uses it, so its transfer stage runs SAPIEN too.
defaults:
  - smoke
name: smoke_grid_${env.task}
env:
  backend: grid
  num_envs: 4
  house:
    pool: 8
