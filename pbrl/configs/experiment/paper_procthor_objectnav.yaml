# @package _global_
# The paper's procthor objectnav setting (Sec. 4.1): CLIP RN50 at 224, Adam 3e-4, 130M steps.
# Paper: 8 GPUs, 80 samplers. Here: ManiSkill's GPU backend with many envs per process, one process
# per GPU under torchrun (DD-PPO style):  torchrun --nproc_per_node=8 -m pbrl.cli train experiment=paper_procthor_objectnav
# Needs the CLIP RN50 weights: model.visual_encoder.weights=/path/to/RN50.pt (or =random, explicitly).
defaults:
  - override /task: objectnav
  - override /house: procthor
  - override /model: clip_rn50
name: paper_procthor_objectnav
device: cuda
env:
  sim_backend: gpu
  num_envs: 64           # per GPU process
  mirror_probability: 0.5
  randomize_materials: 0.8
  house:
    change_every: 20
collector:
  num_workers: 1
  total_frames: 130000000
algo:
  rollout_length: 32
  rollout_schedule: [[10000000, 64], [20000000, 128]]
checkpoint:
  every_frames: 1000000
