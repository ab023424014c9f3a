# pbrl demo: the whole pipeline on this machine (README's main command).
#   train cpu_quick (or reuse/resume the checkpoint it made before; ObjectNav: + a specialist and a distilled
#   student, fine-tuned from it) → the K+1 prioritisation table
#   → episodes to MCAP → a simulated user's weights inferred by group comparison and from language.
#   pbrl demo                      ~20 min on 2 CPU cores
#   pbrl demo pipeline=smoke       seconds (CI)
#   pbrl demo task=fleenav scenario=...
defaults:
  - pipeline: full
  - task: objectnav        # objectnav | fleenav (the train config group: sets env.task)
  - _self_
  - override hydra/job_logging: pbrl_command   # <job>.log in the run dir; stdout is the result
scenario: null           # a key of pbrl/configs/scenarios/<task>.yaml; null = the first one
out_dir: outputs/demo
seed: 0
torch_threads: null       # torch CPU threads of this command; null = every core this process may use

# the Hydra app pbrl.commands.demo: its run dir (.hydra/ with the composed config, demo.log) is where
# the outputs go; the config is checked before Hydra writes anything there (pbrl.commands.common.CheckFirst)
hydra:
  run:
    dir: ${out_dir}
  job:
    chdir: false
  callbacks:
    check_first:
      _target_: pbrl.commands.common.CheckFirst
