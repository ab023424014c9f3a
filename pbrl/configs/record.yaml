# pbrl record: N episodes of a policy written to one MCAP file (layout: docs/mcap_format.md), to look
# at in Foxglove Studio and to read back with pbrl.data.EpisodeDataset (e.g. for weight inference).
#   pbrl record checkpoint=runs/x/last.pt episodes=100
#   pbrl record policy=scripted task=fleenav episodes=5 env.house.preset=small
#   pbrl record policy=random reward_weights.mode=fixed reward_weights.weights=[0.6,0.1,0.1,0.1,0.1]
defaults:
  - task: null           # task=objectnav | task=fleenav; unset = the checkpoint's task (objectnav without one)
  - _self_
  - override hydra/job_logging: pbrl_command   # <job>.log in the run dir; stdout is the result

policy: ours             # ours (needs checkpoint) | random | scripted | untrained (random-init network)
checkpoint: null         # a training checkpoint (pbrl train); its hash and step go into the file
episodes: 10
seed: 0                  # episode batch i is reset with seed + i (house, start pose, goal); sampling seeded likewise
deterministic: false     # true: argmax actions; false: sampled
random_prob: 0.1         # policy=scripted: chance of a random move/turn (its log-probabilities are recorded)
model: {}                # policy=untrained: model config for make_actor_critic
reward_weights:          # w per episode batch (one episode per batch on the CPU backend)
  mode: dirichlet        # dirichlet (Dirichlet(1) draws) | fixed (weights) | list (rows of weights, cycled)
  weights: null
  seed: 0                # dirichlet: seed of the draws
env:                     # a checkpoint keeps its own resolution / obs_mode
  resolution: 64
  obs_mode: rgb
  max_steps: 500
  num_envs: 1            # >1 needs ManiSkill's GPU backend
  backend: sapien        # recording renders the camera: a grid-trained policy is recorded in SAPIEN (rgb+state)
  house:
    preset: null         # null = the checkpoint's (procthor without one); procthor | robothor | small | small_clutter | small_shortcuts
    split: val
out: outputs/record/episodes.mcap
overwrite: false
image_format: jpeg       # jpeg (small, lossy) | png (lossless)
jpeg_quality: 90
compression: zstd        # zstd | lz4 | none (per chunk)
chunk_size: 1048576      # bytes; every episode also closes its chunk
step_seconds: 0.1        # time between steps on the file's timeline (Foxglove playback rate)
torch_threads: null       # torch CPU threads of this command; null = every core this process may use

# the Hydra app pbrl.commands.record: its run dir (.hydra/ with the composed config, record.log) is where
# the outputs go; the config is checked before Hydra writes anything there (pbrl.commands.common.CheckFirst)
hydra:
  run:
    dir: ${pbrl.parent:${out}}
  job:
    chdir: false
  callbacks:
    check_first:
      _target_: pbrl.commands.common.CheckFirst
