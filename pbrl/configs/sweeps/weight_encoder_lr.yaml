# wandb sweep over the weight encoder and the learning rate (paper Fig. 9 ablation):
#   wandb sweep pbrl/configs/sweeps/weight_encoder_lr.yaml   then   wandb agent <sweep id>
program: pbrl
method: grid
metric:
  name: train/success
  goal: maximize
parameters:
  model.weight_encoder.name:
    values: [codebook, lookup, raw]
  algo.lr:
    values: [1.0e-4, 3.0e-4, 1.0e-3]
command:
  - ${program}
  - train
  - experiment=cpu_quick
  - ${args_no_hyphens}
