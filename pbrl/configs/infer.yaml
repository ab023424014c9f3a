# pbrl infer: the reward weights w on the simplex for one person (paper Sec. 3.3), saved as JSON.
#   pbrl infer method=demonstration checkpoint=runs/x/last.pt demonstrations=demos.mcap
#   pbrl infer method=pairwise scenario=urgent comparisons.num_queries=100
#   pbrl infer method=group dataset=data/episodes.mcap labels=labels.json   (people's labels, docs/weight_inference.md)
#   pbrl infer method=language instruction="'I am late, find my phone quickly'"   (quote text with , or apostrophes)
defaults:
  - task: objectnav       # task=objectnav | task=fleenav (the config group of pbrl train; must match the checkpoint)
  - _self_
  - override hydra/job_logging: pbrl_command   # <job>.log in the run dir; stdout is the result
method: demonstration     # demonstration | pairwise | group | language
checkpoint: null          # trained policy (pbrl train); null: a randomly initialised policy (random_policy below)
task: ${env.task}         # set by the task group
seed: 0
out: outputs/infer/weights.json
overwrite: false          # an existing `out` is an error unless true

# --- demonstration (Eq. 1 through the frozen policy)
demonstrations: null      # .mcap episodes (pbrl record), .pt TensorDict(s), or a directory of them;
                          # null: the simulated user of `scenario` demonstrates (policy rollouts at its w*)
demonstration:
  num_starts: 5           # Adam starts (the first is uniform)
  max_steps: 300          # Adam iterations at most (stops earlier once the loss has converged)
  lr: 0.1
  num_demonstrations: 1   # simulated user only
  episode_steps: 200      # simulated user only: episode length cap

# --- simulated user (pairwise / group labels; demonstrations without a file)
scenario: null            # a key of pbrl/configs/scenarios/<task>.yaml (its expert weights are w*)
user:
  rationality: 1.0        # Bradley-Terry beta
  skip_margin: 0.0        # skip pairs with |w*.(r1 - r2)| below this
  alpha: 0.6666666666666666   # group rule: a group wins with at least alpha*M of the M pairs
  action_noise: 0.0       # demonstrations: chance of a random action per step

# --- pairwise / group comparisons from a labels file on a recorded dataset (no policy, no env)
dataset: null             # an MCAP dataset (pbrl record): the episodes' summed sub-rewards
labels: null              # a labels file (.json / .jsonl, format pbrl-labels v1: docs/mcap_format.md)
suggest: 0                # with dataset + labels: also output this many next queries on the dataset's episodes,
                          # the most informative about w under the current posterior (active queries)

# --- pairwise / group comparisons
comparisons:
  num_queries: 50
  group_size: 2           # M (group only)
  delta: 0.05             # Theorem 1: constraints only where the guarantee holds at this delta
  estimator: posterior_mean   # posterior_mean (mean and std of p(w | labels), Dirichlet(1) prior) | mle (the paper)
  likelihood: alpha_rule  # group: alpha_rule (the user's rule, Supp. A) | pairs (the label holds for each pair)
  informative_skips: null # group: skipped queries enter the likelihood; null = on for posterior_mean + alpha_rule
  num_particles: 2000     # posterior_mean: SMC particles
  prior_concentration: 1.0   # posterior_mean: Dirichlet prior on w (1 = uniform on the simplex; < 1 expects
                             # sparse weights: with Dirichlet(0.3) users, 0.3 gave +0.01 at N=10, +0.04 at N=25)
  active: false           # active query selection (expected information) instead of random queries
  num_candidates: 6       # group, active: candidate queries rolled out per round (one batch of 2*M*this envs)
  recombine: 0            # group, active: also score this many queries assembled from the round's episodes
  carry_over: false       # group, recombine: episodes not shown stay candidates in later rounds (each shown once)
  top_pairs: 0            # group, recombine: half the assembled queries from each split's this many most informative pairs
  rollouts: env           # env: episodes of the policy | synthetic: pbrl/preferences/synthetic.py vectors
  units: auto             # policy: the user and the learner weigh each summed sub-reward as the checkpoint's
                          # training reward does against its task reward (objective_scales: w* and w mean what a
                          # prompt means; the paper presets' units are 1) | raw: the env's sums | auto: policy where
                          # the checkpoint's objectives have fixed units, raw where it normalised each objective's
                          # advantages (algo.objective_advantage_norm), as pbrl serve reads it (docs/weight_inference.md)
  episode_steps: 100      # env: episode length cap
  pool_size: null         # env: roll out a pool of this many episodes and answer each query with the nearest prompt
  shared_start: false     # env: every trajectory of a query starts the same episode (house, goal, start pose), so the
                          # sides differ only by the prompts' behaviour; no pool (docs/weight_inference.md)

# --- language
instruction: null
language:
  backend: offline        # offline (sentence embeddings, no server) | chat (OpenAI-compatible endpoint)
  variant: cot            # plain | icl | cot | icl+cot
  base_url: null          # chat: default $OPENAI_BASE_URL; key from $OPENAI_API_KEY (never written)
  model: null             # chat: default $OPENAI_MODEL
  timeout: 60.0
  max_attempts: 3

# --- the policy when there is no checkpoint (randomly initialised; the output JSON says so)
random_policy:
  env: {obs_mode: state, resolution: 64, house: {preset: small}, seed: 0}
  model: {visual_encoder: {name: state_mlp}, weight_encoder: {name: raw}, recurrent: {hidden_size: 64}}
torch_threads: null       # torch CPU threads of this command; null = every core this process may use

# the Hydra app pbrl.commands.infer: its run dir (.hydra/ with the composed config, infer.log) is where
# the outputs go; the config is checked before Hydra writes anything there (pbrl.commands.common.CheckFirst)
hydra:
  run:
    dir: ${pbrl.parent:${out}}
  job:
    chdir: false
  callbacks:
    check_first:
      _target_: pbrl.commands.common.CheckFirst
