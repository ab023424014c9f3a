"""The episode runner on a real (small, 32x32, 15-step) ObjectNav env: seeds reproduce episodes, the
per-episode sums equal a hand-stepped loop's, every weight configuration sees the same episodes."""

import pytest
import torch
from torchrl.envs import Compose, InitTracker, TransformedEnv
from torchrl.envs.utils import step_mdp

from pbrl.envs.torchrl_env import make_env
from pbrl.evaluation.rollout import EpisodeRunner, RandomPolicy, ScriptedPolicy, with_fixed_weights
from pbrl.modules.actor_critic import make_actor_critic

UNIFORM = [0.2] * 5
SAFETY = [0.1, 0.1, 0.1, 0.1, 0.6]


@pytest.fixture(scope="module")
def env():
    e = make_env(
        {
            "task": "objectnav",
            "resolution": 32,
            "max_steps": 15,
            "house": {"preset": "small", "split": "val"},
            "reward_weights": {"mode": "none"},
        }
    )
    yield e
    e.close()


def _summary(results):
    return [(r.seed, r.steps, r.house["seed"], r.goal, r.sub_rewards, r.metrics, r.task_reward) for r in results]


def test_sums_equal_hand_stepped_loop(env):
    runner = EpisodeRunner(env, ScriptedPolicy(env, random_prob=0.3), env.objectives)
    results = runner.run(SAFETY, 2, seed=7)
    assert [r.seed for r in results] == [7, 8]
    for r in results:  # the same episode, stepped by hand with env.step
        weighted = with_fixed_weights(env, SAFETY)
        policy = ScriptedPolicy(env, random_prob=0.3)
        policy.reseed(r.seed)
        weighted.set_seed(r.seed)
        td = weighted.reset()
        total, task, steps = torch.zeros(5), 0.0, 0
        while True:
            td = weighted.step(policy(td))
            total += td["next", "sub_rewards"].reshape(5)
            task += float(td["next", "task_reward"])
            steps += 1
            assert torch.allclose(
                td["next", "reward"],
                (td["next", "sub_rewards"] * torch.tensor(SAFETY)).sum(-1, keepdim=True) + td["next", "task_reward"],
                atol=1e-6,
            )
            if td["next", "done"].any():
                break
            td = step_mdp(td)
        assert steps == r.steps
        assert list(r.sub_rewards.values()) == pytest.approx(total.tolist(), abs=1e-5)
        assert r.task_reward == pytest.approx(task)
        assert r.metrics["episode_length"] == steps
        assert r.reward_weights == pytest.approx(SAFETY)


def test_identical_seeds_identical_results_and_trajectories(env):
    wb = with_fixed_weights(env, UNIFORM)  # only to read the specs the policy is built from
    ac = make_actor_critic({}, wb.observation_spec, env.action_spec).eval()
    penv = TransformedEnv(env, Compose(InitTracker(), ac.recurrent_state_primer()))
    seen = []
    runner = EpisodeRunner(penv, ac.get_policy_operator(), env.objectives, deterministic=False, on_episode=seen.append)
    torch.manual_seed(123)
    a = runner.run(UNIFORM, 2, seed=0)
    torch.manual_seed(456)  # the caller's RNG does not matter: each batch is seeded by its episode seed
    b = runner.run(UNIFORM, 2, seed=0)
    assert _summary(a) == _summary(b)
    assert len(seen) == 4 and all(r.trajectory is not None for r in seen)
    t = seen[0].trajectory
    assert t["pose"].shape == (seen[0].steps, 4) and t["rgb"].shape == (seen[0].steps, 32, 32, 3)
    assert torch.allclose(t["next", "sub_rewards"].sum(0), torch.tensor(list(seen[0].sub_rewards.values())), atol=1e-5)
    assert torch.equal(seen[0].trajectory["action"], seen[2].trajectory["action"])
    c = runner.run(UNIFORM, 2, seed=5)
    assert [r.house["seed"] for r in c] != [r.house["seed"] for r in a]  # other seeds: other episodes


def test_every_weight_sees_the_same_episodes(env):
    runner = EpisodeRunner(env, RandomPolicy(env.action_spec), env.objectives)
    u, s = runner.run(UNIFORM, 2, seed=3), runner.run(SAFETY, 2, seed=3)
    # the random policy ignores w, so with the same seeds the episodes are the same; only w differs
    assert _summary(u) == _summary(s)
    assert u[0].reward_weights != s[0].reward_weights
    assert u[0].trajectory is None  # not kept unless asked


def test_bad_weights(env):
    runner = EpisodeRunner(env, RandomPolicy(env.action_spec), env.objectives)
    with pytest.raises(ValueError, match=r"K=5 entries .*got shape \(3,\)"):
        runner.run([0.3, 0.3, 0.4], 1)
    with pytest.raises(ValueError, match="episodes must be >= 1"):
        runner.run(UNIFORM, 0)
    with pytest.raises(ValueError, match="simplex|sum|weights"):
        runner.run([0.5, 0.5, 0.5, 0.0, 0.0], 1)


@pytest.mark.slow
def test_batched_episodes_in_parallel_workers():
    """B = 2 envs (TorchRL ParallelEnv, as the CPU backend batches): each env's first episode is cut at its
    own first done while the other keeps going; batches are reproducible and trimmed to N episodes."""
    import functools

    from torchrl.envs import EnvCreator, ParallelEnv

    from pbrl.envs.tasks import EPISODE_METRICS

    cfg = {
        "task": "objectnav",
        "resolution": 32,
        "max_steps": 10,
        "house": {"preset": "small", "split": "val"},
        "reward_weights": {"mode": "none"},
    }
    penv = ParallelEnv(2, EnvCreator(functools.partial(make_env, cfg)))
    try:
        objectives = ("time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety")
        runner = EpisodeRunner(
            penv,
            RandomPolicy(penv.action_spec),
            objectives,
            metric_keys=EPISODE_METRICS["objectnav"],
            max_steps=10,
            keep_trajectory=True,
        )
        a, b = runner.run(UNIFORM, 3, seed=4), runner.run(UNIFORM, 3, seed=4)
        assert [(r.seed, r.index) for r in a] == [(4, 0), (4, 1), (5, 0)]
        for x, y in zip(a, b):
            assert (x.steps, x.sub_rewards, x.metrics) == (y.steps, y.sub_rewards, y.metrics)
            assert x.metrics["episode_length"] == x.steps == x.trajectory.shape[0]
            assert x.trajectory["next", "done"][-1].all() and not x.trajectory["next", "done"][:-1].any()
            assert torch.allclose(
                x.trajectory["next", "sub_rewards"].sum(0), torch.tensor(list(x.sub_rewards.values())), atol=1e-5
            )
    finally:
        penv.close()


def test_untrained_policy_is_seeded_and_runs_in_its_env():
    """The one builder of a randomly initialised policy (eval, record and infer without a checkpoint):
    the same seed gives the same weights, and the env it returns carries ``is_init`` and the GRU state."""
    from pbrl.envs.torchrl_env import make_env
    from pbrl.training.env_factory import untrained_policy

    cfg, model = _tiny_grid(num_envs=2)
    env_a, ac_a = untrained_policy(make_env(cfg), model, 5, seed=3)
    env_b, ac_b = untrained_policy(make_env(cfg), model, 5, seed=3)
    for (k, a), b in zip(ac_a.state_dict().items(), ac_b.state_dict().values()):
        assert torch.equal(a, b), k
    assert not any(p.requires_grad for p in ac_a.parameters())
    runner = EpisodeRunner(env_a, ac_a.get_policy_operator(), env_a.base_env.objectives, deterministic=True)
    results = runner.run(UNIFORM, 2, seed=0)
    assert len(results) == 2 and all(1 <= r.steps <= 8 for r in results)
    assert set(results[0].metrics) == {"success", "spl", "distance_to_goal", "episode_length", "collisions"}
    env_a.close()
    env_b.close()


def test_run_each_gives_every_env_its_own_prompt_and_batches_the_pool():
    """``run_each``: one episode per row of w (each env of a batch under its row); a row's episode is the
    same as ``run`` of that row alone on the same batch seed and env; a batched PolicyRollouts pool
    equals the pool's rows run one batch at a time."""
    from pbrl.envs.torchrl_env import make_env
    from pbrl.preferences.policy_rollouts import PolicyRollouts
    from pbrl.training.env_factory import untrained_policy

    cfg, model = _tiny_grid(num_envs=3, pool=3)
    env, ac = untrained_policy(make_env(cfg), model, 5, seed=3)
    runner = EpisodeRunner(env, ac.get_policy_operator(), env.base_env.objectives, deterministic=False)
    w = torch.eye(5)[:4]
    results = runner.run_each(w, seed=7)
    assert [r.reward_weights for r in results] == w.tolist()
    assert [r.seed for r in results] == [7, 7, 7, 8] and [r.index for r in results] == [0, 1, 2, 0]
    alone = runner.run(w[1].tolist(), 3, seed=7)[1]  # env 1 of batch seed 7, all envs under w[1]
    assert alone.sub_rewards == results[1].sub_rewards and alone.steps == results[1].steps
    with pytest.raises(ValueError, match="weights must be"):
        runner.run_each(torch.ones(5) / 5)
    pool = PolicyRollouts(runner, seed=11, pool_size=5, progress=False)
    assert pool.pool_returns.shape == (5, 5) and pool.episodes == 5
    first = runner.run_each(torch.as_tensor(pool.pool_weights[:3], dtype=torch.float32), seed=11)
    assert pool.pool_returns[:3].tolist() == [[r.sub_rewards[k] for k in runner.objectives] for r in first]


def _tiny_grid(num_envs: int, **house) -> tuple[dict, dict]:
    """A grid-backend ObjectNav env config (state obs, 8 steps, validation small houses) and a tiny
    random-init state policy for it."""
    env = {
        "task": "objectnav",
        "backend": "grid",
        "obs_mode": "state",
        "num_envs": num_envs,
        "max_steps": 8,
        "house": {"preset": "small", "split": "val", **house},
        "reward_weights": {"mode": "none"},
    }
    model = {
        "visual_encoder": {"name": "state_mlp"},
        "weight_encoder": {"name": "raw"},
        "recurrent": {"hidden_size": 16},
    }
    return env, model


def test_shared_start_runs_every_row_from_the_first_envs_episode():
    """``run_each(shared_start=True)``: every row starts the episode the first env draws on the seed
    (same house, start pose, goal), so equal prompts give equal episodes with a deterministic policy;
    another seed gives another start. ``PolicyRollouts(shared_start)`` does one such batch per query."""
    from pbrl.preferences.policy_rollouts import PolicyRollouts
    from pbrl.training.env_factory import untrained_policy

    cfg, model = _tiny_grid(num_envs=4, pool=6)
    env, ac = untrained_policy(make_env(cfg), model, 5, seed=2)
    runner = EpisodeRunner(env, ac.get_policy_operator(), env.base_env.objectives, keep_trajectory=True)
    w = torch.stack([torch.eye(5)[0], torch.eye(5)[0], torch.eye(5)[2], torch.ones(5) / 5])
    starts = []
    for seed in (3, 4):
        results = runner.run_each(w, seed=seed, shared_start=True)
        first = [tuple(r.trajectory[0]["pose"].tolist()) for r in results]
        goals = {r.trajectory[0]["goal"].item() for r in results}
        assert len(set(first)) == 1 and len(goals) == 1, (first, goals)
        assert results[0].sub_rewards == results[1].sub_rewards and results[0].steps == results[1].steps
        starts.append(first[0])
    assert starts[0] != starts[1]
    plain = runner.run_each(w, seed=3)
    assert len({tuple(r.trajectory[0]["pose"].tolist()) for r in plain}) > 1  # without: each env its own
    rollouts = PolicyRollouts(runner, seed=5, shared_start=True)
    r1, r2 = rollouts.query(w[:2].numpy(), w[:2].numpy())  # row j of both groups from start j
    assert r1.shape == r2.shape == (2, 5) and rollouts.episodes == 4
    assert r1.tolist() == r2.tolist()  # same prompts from the same start: same episode
    for j, seed in enumerate((5, 7)):  # pair j: one shared-start batch of 2 on the next seed
        res = runner.run_each(torch.stack([w[j], w[j]]), seed=seed, shared_start=True)
        assert r1[j].tolist() == [res[0].sub_rewards[k] for k in runner.objectives]
    # several queries in one call (an active round's candidates): the rows of every group, in order
    a, b = PolicyRollouts(runner, seed=9), PolicyRollouts(runner, seed=9)
    got = a.queries([(w[:1].numpy(), w[1:2].numpy()), (w[2:3].numpy(), w[3:4].numpy())])
    rows = b(w.numpy())
    assert [g.tolist() for pair in got for g in pair] == [[r] for r in rows.tolist()]
    with pytest.raises(ValueError, match="cannot use a trajectory pool"):
        PolicyRollouts(runner, seed=5, pool_size=8, shared_start=True)


def test_grid_episodes_name_the_house_and_goal_they_started_in():
    """Results of the grid backend carry their house and goal (read from the task at the batch's
    reset), as the SAPIEN env's do."""
    from pbrl.evaluation.rollout import task_rules
    from pbrl.training.env_factory import untrained_policy

    cfg, model = _tiny_grid(num_envs=4, pool=50, change_every=1)
    env, ac = untrained_policy(make_env(cfg), model, 5, seed=4)
    runner = EpisodeRunner(env, ac.get_policy_operator(), env.base_env.objectives, deterministic=False)
    results = runner.run(UNIFORM, 4, seed=6)
    rules = task_rules(env)
    env.set_seed(6)
    env.reset()
    started = [int(h.seed) for h in rules.houses]
    assert [r.house["seed"] for r in results] == started
    assert all(r.goal in rules.target_categories for r in results)


def test_replay_starts_another_tables_episodes_and_rejects_bad_files(tmp_path):
    """``pbrl eval replay=``: a table's uniform-row episodes (house, start pose, goal, as its
    episodes.jsonl records them) restart one per batch in another env, so a transfer compares the two
    backends on the same episodes; a file that cannot say them is an error naming the line."""
    import json

    from pbrl.evaluation.evaluate import Method, check_replay, load_replay
    from pbrl.training.env_factory import untrained_policy

    cfg, model = _tiny_grid(num_envs=3, pool=50, change_every=1)
    env, ac = untrained_policy(make_env(cfg), model, 5, seed=4)
    batched = EpisodeRunner(env, ac.get_policy_operator(), env.base_env.objectives, deterministic=False)
    table = tmp_path / "episodes.jsonl"
    lines = []
    for prio, w in ((None, UNIFORM), ("safety", SAFETY)):
        lines += [
            {"method": "Promptable Behaviors", "prioritized": prio, **r.to_json()} for r in batched.run(w, 3, seed=6)
        ]
    table.write_text("".join(json.dumps(e) + "\n" for e in lines))
    assert all(e["start"] is not None and len(e["start"]["position"]) == 2 for e in lines)

    preset, starts = load_replay(table, 3, "objectnav")
    assert preset == "small" and len(starts) == 3
    one, ac1 = untrained_policy(make_env({**cfg, "num_envs": 1}), model, 5, seed=4)
    single = EpisodeRunner(one, ac1.get_policy_operator(), one.base_env.objectives, deterministic=False)
    check_replay([Method("ours", single, [])], preset)
    replayed = single.run(UNIFORM, 3, seed=0, starts=starts)
    assert [(r.house, r.goal, r.start) for r in replayed] == [(e["house"], e["goal"], e["start"]) for e in lines[:3]]
    plain = single.run(UNIFORM, 3, seed=0)
    assert [r.house for r in plain] != [r.house for r in replayed]  # without replay: its own draws
    # on the table's seed, episode e samples from episode e's noise (EpisodeNoise) whatever the batch:
    # the same backend replays the table's sampled episodes step for step
    again = single.run(UNIFORM, 3, seed=6, starts=starts)
    assert [(r.steps, r.sub_rewards) for r in again] == [(e["steps"], e["sub_rewards"]) for e in lines[:3]]
    # episode-major (every row of an episode before the next episode: what a replayed table runs) gives
    # each row's episodes of a row-by-row run, in order; on_results sees every batch of every row
    seen = []
    rows = single.run_rows([UNIFORM, SAFETY], 3, seed=6, starts=starts, on_results=lambda j, res: seen.append(j))
    by_row = [single.run(w, 3, seed=6, starts=starts) for w in (UNIFORM, SAFETY)]
    assert [[r.to_json() for r in x] for x in rows] == [[r.to_json() for r in x] for x in by_row]
    assert seen == [0, 1, 0, 1, 0, 1]

    with pytest.raises(ValueError, match="runs one episode per batch; ours's env holds 3"):
        check_replay([Method("ours", batched, [])], preset)
    with pytest.raises(
        ValueError, match=r"in 'procthor' houses, ours's env builds 'small' \(set env.house.preset=procthor\)"
    ):
        check_replay([Method("ours", single, [])], "procthor")
    with pytest.raises(ValueError, match="no such file"):
        load_replay(tmp_path / "none.jsonl", 3, "objectnav")
    with pytest.raises(ValueError, match="3 episodes in its uniform row, episodes=4"):
        load_replay(table, 4, "objectnav")
    cut = tmp_path / "cut.jsonl"
    cut.write_text(table.read_text()[:-40])
    with pytest.raises(ValueError, match=r"line 6 is not JSON .*truncated"):
        load_replay(cut, 3, "objectnav")
    old = tmp_path / "old.jsonl"
    old.write_text("".join(json.dumps({k: v for k, v in e.items() if k != "start"}) + "\n" for e in lines))
    with pytest.raises(ValueError, match="line 1 lacks its house, start or goal"):
        load_replay(old, 3, "objectnav")
    one.close()
    env.close()


def test_episode_noise_samples_the_policy_and_is_keyed_by_episode():
    """Gumbel-max on per-episode noise: the actions are samples of softmax(logits) (frequencies over
    20,000 episodes), with matching log-probabilities, and episode e's noise depends on (seed, e)
    only, not on which other episodes share its batch."""
    from tensordict import TensorDict

    from pbrl.evaluation.rollout import EpisodeNoise

    logits = torch.tensor([1.0, 0.0, -1.0, 0.5])

    def policy(td):  # a fixed categorical policy: writes logits and its own (replaced) sample
        n = td.batch_size[0]
        return td.update(
            {
                "logits": logits.expand(n, 4),
                "action": torch.zeros(n, dtype=torch.long),
                "action_log_prob": torch.zeros(n),
            }
        )

    n = 20_000
    sampler = EpisodeNoise(policy, seed=3, episodes=range(n), steps=2)
    out = sampler(TensorDict({}, batch_size=[n]))
    freq = torch.bincount(out["action"], minlength=4).float() / n
    assert torch.allclose(freq, torch.softmax(logits, 0), atol=0.012), freq
    assert torch.allclose(out["action_log_prob"], torch.log_softmax(logits, 0)[out["action"]])
    assert not torch.equal(sampler(TensorDict({}, batch_size=[n]))["action"], out["action"])  # step 1: fresh noise
    with pytest.raises(RuntimeError, match="asked for step 2"):
        sampler(TensorDict({}, batch_size=[n]))

    some = EpisodeNoise(policy, seed=3, episodes=[5, 17, 123], steps=2)(TensorDict({}, batch_size=[3]))
    assert torch.equal(some["action"], out["action"][[5, 17, 123]])
    other_seed = EpisodeNoise(policy, seed=4, episodes=range(200), steps=1)(TensorDict({}, batch_size=[200]))
    assert not torch.equal(other_seed["action"], out["action"][:200])


def test_the_network_steps_only_the_envs_still_in_an_episode():
    """An evaluation batch runs until its longest episode ends; the policy network then runs on only
    the envs that TorchRL's rollout still steps (``on_active_rows``), and every episode comes out as
    with the network on the whole batch (a plain callable, which the runner cannot subset), for sampled
    and argmax actions, trajectories included (the actions exactly, the network's outputs up to float
    rounding: the rollout's stored steps must not see the rows written back)."""
    from tensordict.nn import TensorDictModuleBase

    from pbrl.training.env_factory import untrained_policy

    class Recording(TensorDictModuleBase):
        def __init__(self, inner):
            super().__init__()
            self.inner, self.in_keys, self.out_keys, self.sizes = inner, inner.in_keys, inner.out_keys, []

        def forward(self, td):
            self.sizes.append(td.batch_size[0])
            return self.inner(td)

    cfg, model = _tiny_grid(num_envs=16, pool=8)
    cfg["max_steps"] = 40
    env, ac = untrained_policy(make_env(cfg), model, 5, seed=3)
    op = ac.get_policy_operator()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the runner subsets on one thread only (an evaluation process per core)
    try:
        _compare_subset_with_whole_batch(env, op, Recording)
        torch.set_num_threads(2)  # on two, the network runs on the whole batch
        rec = Recording(op)
        EpisodeRunner(env, rec, env.base_env.objectives).run(SAFETY, 16, seed=5)
        assert set(rec.sizes) == {16}
    finally:
        torch.set_num_threads(threads)


def _compare_subset_with_whole_batch(env, op, Recording):
    for deterministic in (False, True):
        rec = Recording(op)
        kw = {"deterministic": deterministic, "keep_trajectory": True}
        subset = EpisodeRunner(env, rec, env.base_env.objectives, **kw).run(SAFETY, 16, seed=5)
        full = EpisodeRunner(env, lambda td: op(td), env.base_env.objectives, **kw).run(SAFETY, 16, seed=5)
        assert _summary(subset) == _summary(full)
        for a, b in zip(subset, full):
            assert torch.equal(a.trajectory["action"], b.trajectory["action"])
            for key in ("logits", "action_log_prob", ("next", "recurrent_state")):
                assert torch.allclose(a.trajectory[key], b.trajectory[key], atol=1e-5), key
        assert len({r.steps for r in full}) > 1  # episodes of different lengths: some steps were partial
        assert rec.sizes[0] == 16 and min(rec.sizes) < 16, rec.sizes
