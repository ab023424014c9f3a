# @package _global_
# The default pipeline: 16.3 minutes on a 2-core CPU machine with no GPU in a fast hour, 24.9 in a slower one (README);
# 19.8 with set-up in session 29, 18.7 in session 30, 18.8 in session 31, 20.3 and 21.7 in session 32 (slower hours),
# 19.8 in session 33 with the specialists side by side (a slower hour still), 16.8 in session 34 (lanes; a faster hour).
train:
  experiment: cpu_quick
  overrides: []          # extra `pbrl train` overrides, e.g. ["collector.total_frames=100000"]
  parallel: auto         # the specialists trained side by side, each in its own process: auto = one per usable core,
                         # 1 = one after another in this process (the same checkpoints either way; session 33)
  distill:               # per task: per-prompt distillation after the run above (docs/training.md, sessions 21, 23, 25);
    objectnav:           # a task not listed here trains the one run. Off: train.distill={}
      frames: 400000     # each fine-tune below unless its own overrides say otherwise (~2 min per 400k on a fast hour here)
      fine_tune: ["algo.objective_scale_schedule=[[0,1.0]]", checkpoint.every_frames=100000]  # all: full scales
      specialists:       # objective: overrides of its copy fine-tuned at the K+1 table's prompt for it (fixed w)
        object_exploration: [algo.objective_scales.object_exploration=23.4]   # 2x: the scale where it tours
        house_exploration: [collector.total_frames=100000,    # 1x, stopped while it tours and still finds the goal
                            "collector.stop_when={metric:sub_return/house_exploration,at_least:2.6}"]
                            # (session 26): touring runs away at this prompt, at a pace that differs by seed (seed 0
                            # ends at its cap, 102k frames, at 2.5; seed 1 stops at 8k, seed 2 at 53k); by 200k it tours until T.
                            # The cap also sets the entropy schedule (linear over collector.total_frames)
        time_efficiency: [algo.objective_scales.safety=0.0, collector.total_frames=200000]  # the short, exposed route
        safety: [algo.objective_scales.safety=9.0, collector.total_frames=200000]           # 4x: the longer, safer route
      # then:            # objective: a specialist fine-tuned once more, from itself, with its overrides and then these;
                         # that copy teaches the student (trained after it in the same lane). Probed (session 35, not
                         # adopted): +train.distill.objectnav.then={safety:['env.reward_weights.weights=[0.025,...,0.9]']},
                         # the safety specialist again at the sweep's top: seed 0's sweep >= 0.9 everywhere on 2,048
                         # episodes per point but time +0.77 on the demo's 512, and seed 1 worse (safety +0.43, was +0.83)
      base_teaches: []   # prompts the first run teaches itself (house exploration until session 25)
      student: [algo.objective_scales.object_exploration=17.55, "algo.teacher_coef_schedule=[[0,4.0]]",
                algo.entropy_coef=0.002, algo.entropy_coef_final=0.002,
                algo.objective_scales.safety=4.5,   # 2x: the safety response graded below w_safety = 0.5 (session 25)
                env.reward_weights.spiked_fraction=0.25, "env.reward_weights.spiked_top=[0.2,0.9]",  # a quarter of
                # its episodes on the sweep's lines, and beyond a specialist's prompt more of what sets it apart
                # from the first run at the specialist's own w (not for safety, whose response then falls):
                # sessions 29-30 (algo.teacher_base_prompt: teacher, its default)
                "algo.teacher_guide={time_efficiency:1.0,house_exploration:1.0,object_exploration:1.0}",
                algo.teacher_fade=-2.0]  # beyond a specialist's prompt its KL counts 1 + 2 e (2.6 at w_k = 0.9): the
                # stronger the prompt, the closer the copy; time then responds up to w = 0.9 (session 32)
eval:                    # in the training backend (grid for cpu_quick): fast, many episodes
  episodes: 500          # per weight configuration (K+1 rows), same episodes for every row; at 50 the rows' leads in
                         # time, object and safety were within one standard error (docs/evaluation.md)
  plots: [sweep]         # Fig. 4a: each objective's weight swept; Spearman rho per objective
  overrides: [sweep.points=6, sweep.episodes=512, processes=auto]   # 512 episodes per sweep point
                         # (at 256 one time-out more moved a time point by more than the step between points: session 30);
                         # processes=auto: batches shared out to a process per core (the same episodes)
transfer:                # the same policy in the SAPIEN env (only for a grid-trained policy)
  episodes: 50           # the grid table's first 50, replayed; the summary also scores the grid table on only these
                         # (75 took the session-32 demo to 20.3 min; 150: `./run.sh demo transfer.episodes=150`, docs/evaluation.md)
  plots: [paths]         # Fig. 4b: one episode under uniform and each prioritised w, map + videos
  overrides: [processes=auto]   # the replayed episodes shared out to a SAPIEN env per core
record:
  episodes: 8            # Dirichlet-drawn w, to MCAP (SAPIEN: camera frames in the file)
  overrides: []
infer:
  queries: 25            # group comparisons answered by the simulated user
  group_size: 2          # M
  pool_size: null        # null: a fresh episode per query weight (a pool of 48 answered each query from the nearest prompts)
  active: true           # each query the most informative of 6 candidates under the posterior (docs/weight_inference.md:
                         # urgent user, 10 seeds, raw units: mean cosine 0.813 against 0.749 for random queries on a pool of 48)
  overrides: []
