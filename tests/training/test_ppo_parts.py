"""The training loop's pieces against hand computations."""

import pytest
import torch
from tensordict import TensorDict

from pbrl.training.config import spiked_weights
from pbrl.training.ppo import (
    EpisodeWindow,
    advantage_normalization,
    normalize_per_prompt,
    objective_scales,
    objective_units,
    potential_shaping,
    relabel_prompts,
    rollout_length,
    schedule_factor,
    training_reward,
)


def test_spiked_weights_match_the_paper_prioritisation():
    assert spiked_weights(5, 1, 4) == pytest.approx([1 / 8, 4 / 8, 1 / 8, 1 / 8, 1 / 8])
    assert spiked_weights(3, 0, 3) == pytest.approx([0.6, 0.2, 0.2])
    with pytest.raises(ValueError, match="out of range"):
        spiked_weights(3, 3, 3)
    with pytest.raises(ValueError, match="nu must be > 0"):
        spiked_weights(3, 0, 0)


def test_rollout_length_schedule():
    sched = [[10_000_000, 64], [20_000_000, 128]]
    assert rollout_length(0, 32, sched) == 32
    assert rollout_length(9_999_999, 32, sched) == 32
    assert rollout_length(10_000_000, 32, sched) == 64
    assert rollout_length(25_000_000, 32, sched) == 128


def test_objective_scale_schedule_is_piecewise_linear_and_held_at_the_ends():
    sched = [[300_000, 0.1], [700_000, 1.0], [0, 0.1]]  # unsorted on purpose
    assert schedule_factor(0, sched) == pytest.approx(0.1)
    assert schedule_factor(300_000, sched) == pytest.approx(0.1)
    assert schedule_factor(500_000, sched) == pytest.approx(0.55)  # halfway between 0.1 and 1.0
    assert schedule_factor(700_000, sched) == pytest.approx(1.0)
    assert schedule_factor(5_000_000, sched) == pytest.approx(1.0)
    assert schedule_factor(123, []) == 1.0
    # the factor multiplies the objectives' part of the reward only, not the task reward
    sub = torch.tensor([[[1.0, 2.0]]])
    w = torch.tensor([[[0.25, 0.75]]])
    data = _batch(sub, torch.zeros(1, 1, dtype=torch.bool), w, torch.zeros(1, 1, dtype=torch.bool))
    data["next", "task_reward"] = torch.tensor([[[10.0]]])
    scales = torch.tensor([2.0, 4.0]) * schedule_factor(500_000, sched)
    r = training_reward(data, scales, 0.1)
    assert r.item() == pytest.approx(0.1 * (10.0 + 0.55 * (0.25 * 2 * 1 + 0.75 * 4 * 2)))


def test_a_zero_objective_scale_takes_that_objective_out_of_the_training_reward():
    """A specialist that ignores an objective (the demo's time specialist: safety 0) keeps the others."""
    names = ["time_efficiency", "safety"]
    scales = objective_scales({"safety": 0.0, "time_efficiency": 3.0}, names, "cpu")
    assert scales.tolist() == [3.0, 0.0]
    sub = torch.tensor([[[-0.01, -0.4]]])
    w = torch.tensor([[[0.5, 0.5]]])
    data = _batch(sub, torch.zeros(1, 1, dtype=torch.bool), w, torch.zeros(1, 1, dtype=torch.bool))
    data["next", "task_reward"] = torch.tensor([[[0.0]]])
    assert training_reward(data, scales, 1.0).item() == pytest.approx(0.5 * 3.0 * -0.01)
    for bad in ([1.0, -1.0], [1.0, float("nan")], [1.0, float("inf")]):
        with pytest.raises(ValueError, match="must be 2 numbers >= 0"):
            objective_scales(bad, names, "cpu")


def test_objective_units_are_what_a_prompt_weighs_in_the_training_reward():
    """units ⊙ r, weighed by w, is the objectives' part of training_reward at the same frames, in the
    units of its task reward (reward_scale multiplies both: it is left out of the units)."""
    names = ["time_efficiency", "safety"]
    algo = {
        "reward_scale": 0.1,
        "objective_scales": {"time_efficiency": 20.0, "safety": 4.0},
        "objective_scale_schedule": [[0, 0.5], [100, 1.0]],
    }
    units = objective_units(algo, names, 50)
    assert units.tolist() == pytest.approx([0.75 * 20.0, 0.75 * 4.0])
    sub = torch.tensor([[[-0.01, -0.4]]])
    w = torch.tensor([[[0.3, 0.7]]])
    data = _batch(sub, torch.zeros(1, 1, dtype=torch.bool), w, torch.zeros(1, 1, dtype=torch.bool))
    data["next", "task_reward"] = torch.tensor([[[10.0]]])
    scales = objective_scales(algo["objective_scales"], names, "cpu") * schedule_factor(
        50, algo["objective_scale_schedule"]
    )
    assert training_reward(data, scales, 0.1).item() == pytest.approx(0.1 * (10.0 + (w * units * sub).sum().item()))
    assert objective_units({}, names, 0).tolist() == [1.0, 1.0]  # the paper presets: raw sums
    with pytest.raises(ValueError, match="no fixed units"):
        objective_units({**algo, "objective_advantage_norm": True}, names, 50)


def _batch(sub, done, w, success):
    n, t = done.shape
    nxt = TensorDict(
        {
            "sub_rewards": sub,
            "reward": (sub * w).sum(-1, keepdim=True),
            "done": done[..., None],
            "success": success[..., None],
        },
        batch_size=[n, t],
    )
    return TensorDict({"reward_weights": w, "next": nxt}, batch_size=[n, t])


def test_episode_window_sums_sub_rewards_across_batches():
    win = EpisodeWindow(["a", "b"], size=10, n_envs=2)
    w = torch.tensor([[0.25, 0.75], [0.5, 0.5]])[:, None].expand(2, 3, 2)
    sub = torch.tensor([[[1.0, 0.0], [1.0, 2.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0], [3.0, 0.0]]])
    # env 0 ends at t=1 of the first batch; env 1 runs on into the next batch
    done = torch.tensor([[False, True, False], [False, False, False]])
    win.add(_batch(sub, done, w, torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])))
    assert win.episodes_total == 1
    assert win.rows[0]["sub"].tolist() == [2.0, 2.0] and win.rows[0]["return"] == pytest.approx(0.5 + 1.5)
    done2 = torch.tensor([[False, False, False], [True, False, False]])
    win.add(_batch(sub, done2, w, torch.zeros(2, 3)))
    assert win.episodes_total == 2
    assert win.rows[1]["sub"].tolist() == [3.0 + 0.0, 2.0 + 1.0]  # 3 steps of batch 1 + first of batch 2
    s = win.summary()
    assert s["train/success"] == pytest.approx(0.5)
    assert s["sub_return/a"] == pytest.approx((2.0 + 3.0) / 2)


def test_relabelled_prompts_recompute_the_training_reward_under_the_new_w():
    n, t, k = 6, 4, 3
    w = torch.full((n, t, k), 1.0 / k)
    sub = torch.arange(n * t * k, dtype=torch.float32).reshape(n, t, k) / 10
    task = torch.ones(n, t, 1)
    data = TensorDict(
        {
            "reward_weights": w.clone(),
            "next": TensorDict({"reward_weights": w.clone(), "sub_rewards": sub, "task_reward": task}, [n, t]),
        },
        [n, t],
    )
    torch.manual_seed(3)
    relabel_prompts(data, 0.5)
    new_w = data["reward_weights"]
    changed = (new_w != w).any(-1).any(-1)
    assert int(changed.sum()) == 3  # round(0.5 * 6) sequences
    assert torch.equal(new_w, data["next", "reward_weights"])
    assert torch.allclose(new_w.sum(-1), torch.ones(n, t)) and (new_w >= 0).all()
    assert torch.equal(new_w, new_w[:, :1].expand(n, t, k))  # one w' per sequence
    scales = torch.tensor([1.0, 2.0, 0.5])
    # by hand: 0.1 * (1 + sum_k w_k s_k r_k), with each sequence's own (new or kept) w
    expected = 0.1 * (1.0 + (new_w * scales * sub).sum(-1, keepdim=True))
    assert torch.allclose(training_reward(data, scales, 0.1), expected)
    # the same seed draws the same w'
    again = data.clone()
    again["reward_weights"] = w.clone()
    again["next", "reward_weights"] = w.clone()
    torch.manual_seed(3)
    relabel_prompts(again, 0.5)
    assert torch.equal(again["reward_weights"], new_w)
    with pytest.raises(ValueError, match="relabel_fraction"):
        relabel_prompts(data, 1.5)


def _gae_batch(reward, value, next_value, done, truncated=None):
    n, t = done.shape
    nxt = TensorDict(
        {
            "reward": reward,
            "done": done[..., None],
            "terminated": (done & ~truncated)[..., None] if truncated is not None else done[..., None],
            "truncated": (truncated if truncated is not None else torch.zeros_like(done))[..., None],
            "state_value": next_value,
        },
        batch_size=[n, t],
    )
    td = TensorDict({"state_value": value, "next": nxt}, batch_size=[n, t])
    td.refine_names(None, "time")
    return td


def test_per_objective_advantages_combined_by_w_equal_gae_on_the_scalarised_reward():
    """GAE is linear: GAE over [task, s ⊙ r] columns with values V_j, then · [1, w], must equal GAE
    on the scalar training reward with V = V_task + Σ w_k V_k (terminations and truncations included)."""
    from torchrl.objectives.value import GAE

    from pbrl.training.ppo import ObjectiveGAE, combine_advantages, objective_rewards

    g = torch.Generator().manual_seed(0)
    n, t, k = 3, 7, 4
    sub = torch.randn(n, t, k, generator=g)
    task = (torch.rand(n, t, 1, generator=g) < 0.2).float() * 10
    done = torch.rand(n, t, generator=g) < 0.25
    truncated = done & (torch.rand(n, t, generator=g) < 0.5)
    w = torch.distributions.Dirichlet(torch.ones(k)).sample((n,))[:, None].expand(n, t, k)
    scales = torch.tensor([2.0, 1.0, 0.5, 3.0])
    data = TensorDict(
        {"reward_weights": w, "next": TensorDict({"sub_rewards": sub, "task_reward": task}, [n, t])}, [n, t]
    )
    vec_reward = objective_rewards(data, scales, 0.1)
    assert torch.allclose(vec_reward, 0.1 * torch.cat([task, scales * sub], -1))
    scalar_reward = training_reward(data, scales, 0.1)
    coef = torch.cat([torch.ones(n, t, 1), w], -1)
    assert torch.allclose((vec_reward * coef).sum(-1, keepdim=True), scalar_reward, atol=1e-6)

    v = torch.randn(n, t, k + 1, generator=g)
    v_next = torch.randn(n, t, k + 1, generator=g)
    vec = _gae_batch(vec_reward, v, v_next, done, truncated)
    ObjectiveGAE(gamma=0.9, lmbda=0.8, value_network=None)(vec)
    scalar = _gae_batch(
        scalar_reward, (v * coef).sum(-1, keepdim=True), (v_next * coef).sum(-1, keepdim=True), done, truncated
    )
    GAE(gamma=0.9, lmbda=0.8, value_network=None)(scalar)
    assert vec["advantage"].shape == (n, t, k + 1)
    assert torch.allclose(combine_advantages(vec["advantage"], w), scalar["advantage"], atol=1e-5)

    # normalised: each column divided by its std over the batch before the weighting
    adv = vec["advantage"]
    sd = adv.reshape(-1, k + 1).std(0)
    assert torch.allclose(combine_advantages(adv, w, normalize=True), ((adv / sd) * coef).sum(-1, keepdim=True))
    # the scales' schedule weighs the normalised objective columns (the task column keeps weight 1)
    low = combine_advantages(adv, w, normalize=True, objective_factor=0.1)
    expected = adv[..., :1] / sd[0] + 0.1 * ((adv[..., 1:] / sd[1:]) * w).sum(-1, keepdim=True)
    assert torch.allclose(low, expected, atol=1e-6)
    # per-objective gains (algo.objective_advantage_gains) with the factor: column k weighs 0.1 g_k w_k
    gains = torch.tensor([3.0, 1.0, 0.5, 2.0])
    gained = combine_advantages(adv, w, normalize=True, objective_factor=0.1 * gains)
    expected = adv[..., :1] / sd[0] + (0.1 * gains * (adv[..., 1:] / sd[1:]) * w).sum(-1, keepdim=True)
    assert torch.allclose(gained, expected, atol=1e-6)


def test_per_objective_critic_has_one_value_per_objective_and_the_task():
    from pbrl.modules.actor_critic import make_actor_critic

    cfg = {"visual_encoder": {"name": "state_mlp"}, "critic": "per_objective", "recurrent": {"hidden_size": 16}}
    model = make_actor_critic(cfg, num_objectives=5, num_actions=6, state_dim=9)
    assert model.config["resolved"]["value_outputs"] == 6
    assert model.get_value_head().module.out_features == 6
    with pytest.raises(ValueError, match="model.critic"):
        make_actor_critic({**cfg, "critic": "vector"}, num_objectives=5, num_actions=6, state_dim=9)


def test_normalised_advantages_drop_a_column_without_reward_but_keep_a_constant_one():
    from pbrl.training.ppo import combine_advantages

    adv = torch.tensor([[[1e-4, 1.0, 2.0]], [[-1e-4, -1.0, 0.0]]])  # [envs=2, T=1, 1 + K=2]
    rewards = torch.tensor([[[0.0, 0.5, 1.0]], [[0.0, -0.5, 0.0]]])  # the task column is zero throughout
    w = torch.tensor([[[0.5, 0.5]], [[0.5, 0.5]]])
    sd = adv.reshape(-1, 3).std(0)
    expected = 0.5 * adv[..., 1:2] / sd[1] + 0.5 * adv[..., 2:3] / sd[2]
    assert torch.allclose(combine_advantages(adv, w, normalize=True, rewards=rewards), expected)
    # time efficiency's reward is the same -0.01 every step, but its return (the episode's length) is
    # not: its column stays (it was dropped as "constant" before, so the time row had no time signal)
    rewards[..., 1] = -0.01
    assert torch.allclose(combine_advantages(adv, w, normalize=True, rewards=rewards), expected)


def test_potential_shaping_telescopes_to_minus_the_start_potential():
    """γΦ(s') − Φ(s), Φ = 0 after a termination: an episode's discounted shaped return is its raw return
    minus Φ(s_0), whatever the path (so no optimal policy changes); a truncated episode keeps γΦ(s_T)."""
    gamma = 0.9
    phi = torch.tensor([[0.5, 0.2, 0.7, 0.4, 0.1]])  # Φ(s_t), t = 0..4; the episode ends by Done at t = 3
    phi_next = torch.tensor([[0.2, 0.7, 0.4, 0.3, 0.6]])  # Φ(s_{t+1}); t = 3's next is the terminal state
    term = torch.tensor([[False, False, False, True, False]])
    data = TensorDict(
        {
            "potential": phi[..., None],
            "next": TensorDict({"potential": phi_next[..., None], "terminated": term[..., None]}, [1, 5]),
        },
        [1, 5],
    )
    f = potential_shaping(data, gamma)[0, :, 0]
    assert f[3].item() == pytest.approx(-0.4)  # Done costs the potential at once
    assert f[1].item() == pytest.approx(0.9 * 0.7 - 0.2)
    episode = sum(gamma**t * f[t].item() for t in range(4))
    assert episode == pytest.approx(-0.5)  # −Φ(s_0)
    assert f[4].item() == pytest.approx(0.9 * 0.6 - 0.1)  # the next episode's first step, not terminated
    # in the training reward it is weighed like the objective it shapes
    sub = torch.zeros(1, 5, 2)
    data["next", "sub_rewards"] = sub
    data["reward_weights"] = torch.tensor([0.25, 0.75]).expand(1, 5, 2)
    data["potential"] = torch.stack([torch.zeros_like(phi), phi], -1)
    data["next", "potential"] = torch.stack([torch.zeros_like(phi_next), phi_next], -1)
    r = training_reward(data, torch.tensor([1.0, 2.0]), 0.1, gamma)[0, :, 0]
    assert torch.allclose(r, 0.1 * 0.75 * 2.0 * f)
    assert torch.equal(training_reward(data, torch.tensor([1.0, 2.0]), 0.1), torch.zeros(1, 5, 1))


def test_per_prompt_advantage_normalisation_standardises_each_largest_objective_group():
    """Groups by argmax w: [a, a, b, b, b, c] → each group's mean 0 and sample std 1; one sample: centred only."""
    w = torch.tensor(
        [[0.6, 0.2, 0.2], [0.5, 0.4, 0.1], [0.1, 0.8, 0.1], [0.2, 0.7, 0.1], [0.0, 0.9, 0.1], [0.1, 0.1, 0.8]]
    )
    adv = torch.tensor([1.0, 3.0, 10.0, 20.0, 60.0, 5.0]).reshape(6, 1)
    out = normalize_per_prompt(adv, w).squeeze(-1)
    # group 0: mean 2, sample std sqrt(2); group 1: mean 30, sample std sqrt((400 + 100 + 900) / 2)
    s1 = (1400 / 2) ** 0.5
    expected = torch.tensor([-1 / 2**0.5, 1 / 2**0.5, -20 / s1, -10 / s1, 30 / s1, 0.0])
    torch.testing.assert_close(out, expected)
    # the batch shape [envs, time, 1] is kept, and a house-heavy group's spread no longer sets the others' scale
    batch = normalize_per_prompt(adv.reshape(2, 3, 1), w.reshape(2, 3, 3))
    torch.testing.assert_close(batch.reshape(-1), expected)
    assert advantage_normalization("prompt") == "prompt"
    with pytest.raises(ValueError, match="algo.normalize_advantage must be true/batch, prompt"):
        advantage_normalization("per_env")


def test_time_limit_terminal_stops_the_bootstrap_at_a_time_out_only():
    """GAE on one episode cut at the step limit: bootstrapped (default), the last advantage is
    r + γ V(s') − V(s); with the time-out marked terminal it is r − V(s). A real termination is
    unchanged either way, and steps that did not end stay bootstrapped."""
    from torchrl.objectives.value import GAE

    from pbrl.training.ppo import end_returns_at_time_limit

    gamma, lmbda = 0.9, 1.0
    reward = torch.tensor([[[1.0], [0.0], [2.0]], [[0.5], [0.5], [0.5]]])
    value = torch.tensor([[[0.3], [0.2], [0.4]], [[0.1], [0.1], [0.1]]])
    next_value = torch.tensor([[[0.2], [0.4], [5.0]], [[0.1], [0.1], [7.0]]])
    done = torch.tensor([[False, False, True], [False, False, True]])
    truncated = torch.tensor([[False, False, True], [False, False, False]])  # env 0 timed out, env 1 terminated

    def last_advantages(cut: bool) -> torch.Tensor:
        td = _gae_batch(reward, value, next_value, done, truncated)
        if cut:
            end_returns_at_time_limit(td)
        GAE(gamma=gamma, lmbda=lmbda, value_network=None)(td)
        return td["advantage"][:, -1, 0]

    boot, cut = last_advantages(False), last_advantages(True)
    assert torch.allclose(boot, torch.tensor([2.0 + 0.9 * 5.0 - 0.4, 0.5 - 0.1]))
    assert torch.allclose(cut, torch.tensor([2.0 - 0.4, 0.5 - 0.1]))
    td = _gae_batch(reward, value, next_value, done, truncated)
    end_returns_at_time_limit(td)
    assert td["next", "terminated"][..., 0].tolist() == done.tolist()
