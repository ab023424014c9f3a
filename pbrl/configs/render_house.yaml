# pbrl render-house: generate a house, roll out an agent, write the top-down map and a video.
defaults:
  - _self_
  - override hydra/job_logging: pbrl_command   # <job>.log in the run dir; stdout is the result
task: objectnav          # objectnav | fleenav
house:
  preset: procthor       # procthor | robothor | small | small_clutter | small_shortcuts
  split: train           # train | val | test (robothor: train | val); house.seed must lie in it; null: any seed
  seed: 3                # the house's generator seed (procthor train: 0..9999; robothor train: 3000000..3000059)
agent: scripted          # scripted (greedy on the distance field) | random
random_prob: 0.1         # scripted agent: chance of a random move/turn
resolution: 128          # camera image size (square)
max_steps: 200
seed: 0                  # episode seed (start pose, goal)
video_format: mp4        # mp4 | gif
out_dir: outputs/render_house
torch_threads: null       # torch CPU threads of this command; null = every core this process may use

# the Hydra app pbrl.commands.render_house: its run dir (.hydra/ with the composed config, render_house.log) is where
# the outputs go; the config is checked before Hydra writes anything there (pbrl.commands.common.CheckFirst)
hydra:
  run:
    dir: ${out_dir}
  job:
    chdir: false
  callbacks:
    check_first:
      _target_: pbrl.commands.common.CheckFirst
