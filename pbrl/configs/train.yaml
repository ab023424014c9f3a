# pbrl train: multi-objective PPO over random reward weights (paper Sec. 3.2).
#   pbrl train experiment=cpu_quick                   a 2-core CPU run (~30 min)
#   pbrl train experiment=paper_procthor_objectnav    the paper's setting (GPUs)
#   pbrl train -m baseline=prioritized baseline.objective=0,1,2,3,4   Prioritized EmbCLIP (K runs)
#   pbrl train experiment=smoke resume=true           continue the last checkpoint in run_dir
defaults:
  - schema@env: env        # keys and types of env (pbrl/configs/schema.py:EnvConfig)
  - task: objectnav        # objectnav | fleenav | mo_gym
  - house: procthor        # procthor | robothor | small | small_clutter | small_shortcuts
  - model: small_cnn       # small_cnn | clip_rn50 | state_mlp   (model.weight_encoder.name=codebook|lookup|raw)
  - algo: ppo
  - baseline: promptable   # promptable | embclip | prioritized
  - _self_
  - experiment: null
  - optional experiment_task: ${experiment}_${task}

name: ${env.task}_${env.house.preset}_${baseline.name}   # outputs/train/<name>
run_dir: ${hydra:runtime.output_dir}
seed: 0
device: auto             # auto | cpu | cuda (the learner and policy; envs follow env.sim_backend)
resume: false            # continue from run_dir/checkpoints/last.pt
init_from: null          # a checkpoint of the same architecture to start the weights from (fine-tuning; fresh optimizer and counters)
torch_threads: null      # torch CPU threads of the learner (and in-process envs); null = torch's default
update_threads: null     # torch CPU threads during the PPO update (in-process envs idle then); null = torch_threads
ranks: 1                 # learner processes on this machine (DD-PPO over gloo, each with its own envs); >1 spawns them (torchrun: its own)

env:
  num_envs: 1            # envs per worker process (ManiSkill's GPU backend: many; CPU: 1)
  max_steps: 500         # T
  reward_weights:
    mode: dirichlet      # w per episode, uniform on the simplex (baselines fix it)

collector:
  num_workers: 2         # env processes (TorchRL ParallelEnv); 1 = in-process
  total_frames: 1000000  # over all workers and ranks
  stop_when: null        # or {metric: sub_return/house_exploration, at_least: 2.5}: end the run early once the mean
                         # of a logged episode metric over a full window (logging.episode_window) reaches at_least

checkpoint:
  every_frames: 50000
  at_exit: true

logging:
  wandb: true            # offline unless WANDB_MODE says otherwise
  wandb_project: pbrl
  jsonl: true            # run_dir/metrics.jsonl
  progress: true         # tqdm bar with frames/s and ETA
  episode_window: 100    # episodes averaged in the logged returns/metrics

hydra:
  run:
    dir: outputs/train/${name}
  sweep:
    dir: outputs/multirun/${name}
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
