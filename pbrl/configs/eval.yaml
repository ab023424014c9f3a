# pbrl eval: the paper's K+1 prioritisation table (uniform w, and each objective prioritised nu x the
# others) over fixed validation seeds; writes table.md, table.csv, episodes.jsonl (+ plots) to out_dir.
#   pbrl eval checkpoint=runs/x/last.pt episodes=50
#   pbrl eval policy=scripted task=fleenav episodes=5 env.house.preset=small plots=[sweep,pareto,paths]
defaults:
  - task: null           # task=objectnav | task=fleenav (as pbrl train); unset = the checkpoints' task (objectnav without one)
  - _self_
  - override hydra/job_logging: pbrl_command   # <job>.log in the run dir; stdout is the result

policy: ours             # ours (needs checkpoint) | random | scripted | untrained (random-init network)
checkpoint: null         # path, or a list of paths (one K+1 block each)
baselines:
  embclip: null          # EmbCLIP checkpoint: one row, under its training weights
  prioritized: []        # Prioritized EmbCLIP: one checkpoint per objective
episodes: 20             # per weight configuration; the same seeds for every row
seed: 0                  # batch b is reset with seed + b (CPU: one episode per batch)
replay: null             # an episodes.jsonl of another pbrl eval: every row starts its uniform row's episodes
                         # (house, start pose, goal), e.g. the SAPIEN transfer on the grid table's episodes
nu: auto                 # auto = the paper's: 4 ObjectNav, 3 FleeNav, 10 RoboTHOR preset
deterministic: false     # true: argmax actions; false: sampled, episode e of every row from the same noise stream
random_prob: 0.1         # policy=scripted: chance of a random move/turn
model: {}                # policy=untrained: model config for make_actor_critic
env:                     # evaluation episodes; a checkpoint keeps its own resolution / obs_mode
  resolution: 64
  obs_mode: rgb
  max_steps: 500
  backend: null          # null = the checkpoint's; sapien runs a grid-trained policy in the rendered env (rgb+state)
  num_envs: null         # null = auto: every episode in one batch on the grid backend, 1 on SAPIEN's CPU backend
  house:
    preset: null         # null = the checkpoint's (procthor without one); procthor | robothor | small | small_clutter | small_shortcuts
    split: val
workers: 1               # >1: a TorchRL ParallelEnv of that many env processes (not with scripted / paths)
processes: 1             # >1 or auto (the usable cores, at most 4): each run's env batches shared out to processes (same episodes)
out_dir: outputs/eval
plots: []                # any of: sweep, pareto, paths (for the first method)
sweep:                   # Fig. 4a: one objective's weight from low to high, the others equal
  objectives: all        # all, or a list of objective names
  low: 0.2
  high: 0.9
  points: 8
  episodes: null         # null = episodes
pareto:                  # Supp. Fig. 7-8: the K+1 table weights + samples drawn from Dirichlet(1)
  pairs: auto            # auto = the paper's pairs, or [[time_efficiency, house_exploration], ...]
  samples: 20
  seed: 0
  episodes: null
paths:                   # Fig. 4b: one episode under uniform and each objective prioritised nu x
  nu: 10
  seed: null             # null = seed
  video: true
  video_format: mp4      # mp4 | gif
torch_threads: null       # torch CPU threads of this command; null = every core this process may use

# the Hydra app pbrl.commands.eval: its run dir (.hydra/ with the composed config, eval.log) is where
# the outputs go; the config is checked before Hydra writes anything there (pbrl.commands.common.CheckFirst)
hydra:
  run:
    dir: ${out_dir}
  job:
    chdir: false
  callbacks:
    check_first:
      _target_: pbrl.commands.common.CheckFirst
