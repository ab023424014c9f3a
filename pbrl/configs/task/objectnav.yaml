# @package _global_
# ObjectNav, K = 5 (time, path efficiency, house exploration, object exploration, safety).
env:
  task: objectnav
nu: 4                    # prioritisation factor of Prioritized EmbCLIP / the eval table (paper Sec. 4.1)
