# pbrl serve: the web interface where a person teaches the robot their preferences
# (docs/web_interface.md). `pbrl serve checkpoint=runs/x/checkpoint.pt port=8000 data_dir=outputs/serve`
defaults:
  - _self_
  - override hydra/job_logging: pbrl_command   # <job>.log in the run dir; stdout is the result
checkpoint: null         # training checkpoint; null = a randomly initialised policy (the page warns)
host: 127.0.0.1          # bind address; only local by default (any other address needs allow_remote=true)
port: 8000
allow_remote: false      # true: allow a non-loopback host; every request then needs the access token
token: null              # access token (>= 16 chars); null: generated and printed when serving remotely
trusted_hosts: []        # extra Host header names (e.g. the machine's DNS name); loopback names and host are always allowed
max_body_bytes: 1048576  # larger request bodies get 413
rollout_cache_size: 256  # rollouts kept in memory (least recently used evicted; evicted ones are rolled out again)
jobs:
  max_pending: 4         # background jobs queued or running at once; more get 429
  keep_finished: 32      # finished jobs kept for polling (older ones are forgotten)
media:
  max_files: 512         # rollout GIFs kept in data_dir/cache/rollouts (least recently used deleted)
data_dir: outputs/serve  # every file the app reads or writes lies inside this folder (but dataset= and labels=)
dataset: null            # an MCAP dataset (pbrl record): Compare then labels pairs / groups of its episodes (no rollouts)
labels: null             # the labels file answers go to (pbrl-labels v1; continued if it exists);
                         # null = data_dir/labels/<dataset stem>.labels.json
labeller: null           # name written with every answer (null: anonymous)
log_level: warning
env:                     # make_env keys; with a checkpoint they override its env config (task: the checkpoint's)
  task: objectnav        # objectnav | fleenav (without a checkpoint)
  resolution: 64         # low: rollouts run on the CPU
  max_steps: 60          # short episodes for comparisons and behaviour views
  house:
    preset: small
    split: train
    seeds: [0]           # the houses episodes are drawn in (one house: the same map for every trajectory)
  seed: 0
model: {}                # model config of the randomly initialised policy (pbrl.modules.actor_critic defaults)
demonstration:
  max_steps: 200         # the person's episode length limit is env.max_steps; this is Adam's
  num_starts: 5          # DemonstrationLearner starts (uniform + Dirichlet draws)
compare:                 # Algorithm 1 (group comparisons)
  group_size: 2          # M trajectories per group
  num_queries: 10        # N: stop after N answers
  active: true           # active queries (information gain) and early stopping
  num_candidates: 3      # candidate group queries rolled out per active round
  gap: 0.1               # Euclidean band between the two weight groups
  stop_std: 0.05         # active: stop when every objective's posterior std <= this
  min_information: 0.01  # active: stop when no candidate query tells more (nats)
  alpha: 0.6667          # the alpha-rule threshold
  delta: 0.05            # Theorem 1's error bound
  num_particles: 1000    # SMC posterior particles
  seed: 0
language:
  backend: offline       # offline (sentence embeddings, no server) | chat (OpenAI-compatible endpoint)
  variant: cot           # plain | icl | cot | icl+cot
  base_url: null         # chat: endpoint base URL (default $OPENAI_BASE_URL)
  model: null            # chat: model name (default $OPENAI_MODEL)
  api_key_env: OPENAI_API_KEY
evaluate:                # the Evaluate tab: blinded choice between methods' behaviours (paper Table 4)
  questions: 3           # questions per run (question i on episode seed + i)
  seed: 200              # first episode seed; also seeds the shuffled order
  dir: evaluations       # answers.csv and win_rates.csv, inside data_dir
  weights: {}            # extra named methods: {name: [w_1, ..., w_K]} (each on the simplex)
  weights_file: null     # or a JSON file {name: [w...] | {objective: w}} (read as data)
behaviour:
  episodes: 2            # episodes shown under the inferred and under uniform weights
  seed: 100              # first episode seed (the same episodes for both weight vectors)
torch_threads: null       # torch CPU threads of this command; null = every core this process may use

# the Hydra app pbrl.commands.serve: its run dir (.hydra/ with the composed config, serve.log) is where
# the outputs go; the config is checked before Hydra writes anything there (pbrl.commands.common.CheckFirst)
hydra:
  run:
    dir: ${data_dir}
  job:
    chdir: false
  callbacks:
    check_first:
      _target_: pbrl.commands.common.CheckFirst
