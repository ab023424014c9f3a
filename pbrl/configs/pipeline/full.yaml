# @package _global_
# The default pipeline: about 30 minutes on a 2-core CPU machine with no GPU.
train:
  experiment: cpu_quick
  overrides: []          # extra `pbrl train` overrides, e.g. ["collector.total_frames=100000"]
eval:
  episodes: 8            # per weight configuration (K+1 rows), same seeds for every row
  plots: [paths]         # Fig. 4b: one episode under uniform and each prioritised w, map + videos
  overrides: []
record:
  episodes: 8            # Dirichlet-drawn w, to MCAP
  overrides: []
infer:
  queries: 10            # group comparisons answered by the simulated user
  group_size: 2          # M
  pool_size: 24          # episodes rolled out once; each query is answered from the nearest prompts
  overrides: []
