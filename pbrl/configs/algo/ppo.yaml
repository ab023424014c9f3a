# @package algo
# PPO as in the authors' release (docs/training.md): Adam 3e-4, clip 0.1, 4 epochs, 1 minibatch.
# Keys and types are checked against pbrl/configs/schema.py:PPOConfig.
defaults:
  - ppo_schema
  - _self_
lr: 3.0e-4
lr_schedule: constant    # constant | linear (to 0 at collector.total_frames)
clip_epsilon: 0.1
value_coef: 0.5
value_loss: l2           # l2 | smooth_l1 | l1 (TorchRL ClipPPOLoss loss_critic_type)
clip_value: true         # clipped value loss: true = at clip_epsilon (the release), a number, or false
entropy_coef: 0.01
entropy_coef_final: null # a number: linear schedule entropy_coef -> entropy_coef_final over total_frames
entropy_coef_schedule: [] # [[frames, coef], ...]: piecewise-linear entropy coefficient (replaces the two above)
epochs: 4
minibatches: 1           # split along envs (whole sequences stay together for the GRU)
max_grad_norm: 0.5
gamma: 0.99
lmbda: 0.95
time_limit_terminal: false  # true: an episode cut at env.max_steps ends its return there (no bootstrap; the state holds the time)
normalize_advantage: minibatch  # batch (= true: over the whole update) | prompt (per largest objective of w) | minibatch (the release) | false
reward_scale: 1.0        # the training reward is reward_scale * (task reward + w·(objective_scales ⊙ r))
objective_scales: null   # null = the paper's w·r; or K multipliers >= 0, one per objective (0: left out)
objective_scale_schedule: []  # [[frames, factor], ...]: piecewise-linear factor on objective_scales (task first, then w)
objective_advantage_norm: false  # model.critic=per_objective only: scale each objective's advantages to unit std before w weighs them
objective_advantage_gains: null  # with objective_advantage_norm: K multipliers of the normalised columns (as objective_scales)
relabel_fraction: 0.0    # share of each update's env sequences given a fresh w' ~ Dirichlet(1) (ppo.relabel_prompts)
rollout_length: 32       # steps per env per update
rollout_schedule: []     # [[frames, length], ...]: longer rollouts later (paper: [[1e7, 64], [2e7, 128]])
# per-prompt distillation (pbrl/training/distillation.py; beyond the paper, off): {objective: checkpoint of a policy, e.g.
# its Prioritized EmbCLIP specialist}; samples whose largest weight is that objective's, at >= teacher_min_weight, add
# coef * KL(teacher || policy) to the loss, coef piecewise linear in frames
teachers: {}
teacher_min_weight: 0.5
teacher_blend: false     # true: every sample is taught by the mixture of its prompt's teachers, teacher k at weight
teacher_blend_power: 1.0 # ∝ w_k^power (teacher_min_weight unused); graded in w_k rather than a step at 0.5
teacher_sharpen: 0.0     # g >= 0: above teacher_min_weight m, teacher k's target is softmax(tau log pi_k), tau = 1 + g (w_k - m)/(1 - m)
teacher_fade: 0.0        # f <= 1: above m, a taught sample's KL counts 1 - f (w_k - m)/(1 - m) (PPO alone at w_k = 1 when f = 1;
                         #   f < 0: the stronger the prompt, the closer the copy of its specialist, session 32);
                         #   one f for all, or {objective: f} (others 0), as teacher_guide
teacher_guide: 0.0       # l >= 0: above m, teacher k's target is softmax(log pi_k + l (w_k - m)/(1 - m) (log pi_k - log pi_base)):
teacher_base: null       #   more of what sets k's teacher apart from teacher_base (the promptable run it was fine-tuned from)
teacher_base_prompt: teacher  # where pi_base is read: teacher = at teacher k's own (fixed) w, so the direction is what
                         #   fine-tuning changed (session 30); sample = at each sample's own w (session 29's: it also
                         #   subtracts the base's own response to w_k, which reverses the guide where that response is large)
teacher_coef_schedule: [[0, 1.0]]
