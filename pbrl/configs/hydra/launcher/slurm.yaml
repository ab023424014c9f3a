# Multirun sweeps on a SLURM cluster through Hydra's submitit launcher (pip install 'pbrl[cluster]'):
#   pbrl train -m hydra/launcher=slurm experiment=paper_procthor_objectnav baseline=prioritized baseline.objective=0,1,2,3,4
# One job per run, one node with 8 GPUs, one task per GPU (DD-PPO ranks through torch.distributed).
defaults:
  - submitit_slurm
timeout_min: 4320
nodes: 1
gpus_per_node: 8
tasks_per_node: 8
cpus_per_task: 10
mem_gb: 400
partition: null
setup:
  - export MASTER_PORT=29500
