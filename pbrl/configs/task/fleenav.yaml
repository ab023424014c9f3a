# @package _global_
# FleeNav, K = 3 (time efficiency, house exploration, safety).
env:
  task: fleenav
nu: 3
