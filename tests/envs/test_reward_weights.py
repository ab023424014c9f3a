"""RewardWeightTransform: per-episode w on Δ_K, scalarised reward, partial resets, MO-Gymnasium."""

import math
import warnings

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from pbrl.envs.reward_weights import RewardWeightTransform

warnings.filterwarnings("ignore", category=UserWarning)


class CountingSubRewardEnv(EnvBase):
    """Batched env with known rewards: env i's episode lasts ``lengths[i]`` steps.

    At step t (1-based) of an episode the sub-rewards are ``[t, -0.5 t, 2]`` and the task reward is
    10 on the last step, 0 otherwise — so the scalarised reward can be checked by hand.
    """

    def __init__(self, lengths=(2, 3, 5)):
        super().__init__(batch_size=torch.Size([len(lengths)]))
        b = len(lengths)
        self.lengths = torch.tensor(lengths).unsqueeze(-1)
        self.observation_spec = Composite(count=Unbounded(shape=(b, 1), dtype=torch.int64), shape=(b,))
        self.reward_spec = Composite(
            sub_rewards=Unbounded(shape=(b, 3)), task_reward=Unbounded(shape=(b, 1)), shape=(b,)
        )
        self.action_spec = Categorical(2, shape=(b,))
        self.count = torch.zeros(b, 1, dtype=torch.int64)

    def _reset(self, tensordict=None):
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:
            self.count = torch.zeros_like(self.count)
        else:
            self.count = torch.where(reset.reshape(self.count.shape), 0, self.count)
        done = torch.zeros_like(self.count, dtype=torch.bool)
        return TensorDict({"count": self.count.clone(), "done": done, "terminated": done.clone()}, self.batch_size)

    def _step(self, tensordict):
        self.count = self.count + 1
        t = self.count.float()
        done = self.count >= self.lengths
        return TensorDict(
            {
                "count": self.count.clone(),
                "sub_rewards": torch.cat([t, -0.5 * t, torch.full_like(t, 2.0)], -1),
                "task_reward": done.float() * 10.0,
                "done": done,
                "terminated": done.clone(),
            },
            self.batch_size,
        )

    def _set_seed(self, seed):
        return seed


def episodes(done_row):
    """Start index of the episode each time step belongs to (done at t ⇒ new episode at t+1)."""
    starts, start = [], 0
    for t, d in enumerate(done_row):
        starts.append(start)
        if d:
            start = t + 1
    return starts


def test_scalar_reward_is_weighted_sum_plus_task_reward_by_hand():
    w = [0.5, 0.25, 0.25]
    env = TransformedEnv(CountingSubRewardEnv(lengths=(3,)), RewardWeightTransform("fixed", w))
    td = env.rollout(3, break_when_any_done=False)
    # t = 1, 2, 3: 0.5 t + 0.25 (-0.5 t) + 0.25 * 2 = 0.375 t + 0.5 ; +10 on the last step
    expected = torch.tensor([0.875, 1.25, 1.625 + 10.0])
    torch.testing.assert_close(td["next", "reward"][0, :, 0], expected)
    assert td["next", "reward"].shape == (1, 3, 1)
    assert td["next", "sub_rewards"].shape == (1, 3, 3)  # kept
    torch.testing.assert_close(td["reward_weights"][0], torch.tensor([w] * 3))


def test_weights_constant_within_episode_and_redrawn_at_partial_resets():
    env = TransformedEnv(CountingSubRewardEnv(lengths=(2, 3, 5)), RewardWeightTransform(seed=0))
    td = env.rollout(12, break_when_any_done=False)
    w, done = td["reward_weights"], td["next", "done"].squeeze(-1)
    torch.testing.assert_close(td["next", "reward_weights"], w)  # carried to "next" unchanged
    scalar = (w * td["next", "sub_rewards"]).sum(-1, keepdim=True) + td["next", "task_reward"]
    torch.testing.assert_close(td["next", "reward"], scalar)
    for i in range(3):
        starts = episodes(done[i].tolist())
        for t in range(12):
            torch.testing.assert_close(w[i, t], w[i, starts[t]])  # constant within the episode
        firsts = sorted(set(starts))
        for a, b in zip(firsts, firsts[1:]):
            assert not torch.allclose(w[i, a], w[i, b])  # re-drawn at each reset of env i
    assert len(set(episodes(done[2].tolist()))) == 3  # env 2 (length 5) reset twice: partial resets happened


def test_full_reset_redraws_and_seed_reproduces():
    draws = []
    for _ in range(2):
        env = TransformedEnv(CountingSubRewardEnv(), RewardWeightTransform(seed=123))
        draws.append(torch.stack([env.reset()["reward_weights"] for _ in range(3)]))
    torch.testing.assert_close(draws[0], draws[1])
    assert not torch.allclose(draws[0][0], draws[0][1])
    assert draws[0].dtype == torch.float32 and draws[0].shape == (3, 3, 3)


def test_unseeded_transform_follows_torch_manual_seed():
    draws = {}
    for s in (0, 0, 1):
        t = RewardWeightTransform(num_objectives=3)  # constructed before seeding: seeds at the first draw
        torch.manual_seed(s)
        draws.setdefault(s, []).append(t.draw(4))
    torch.testing.assert_close(draws[0][0], draws[0][1])
    assert not torch.allclose(draws[0][0], draws[1][0])


def test_dirichlet_draws_cover_the_simplex():
    k, n = 3, 20000
    w = RewardWeightTransform(num_objectives=k, seed=0).draw(n)
    assert w.shape == (n, k) and w.dtype == torch.float32
    assert (w >= 0).all() and torch.allclose(w.sum(-1), torch.ones(n), atol=1e-6)
    torch.testing.assert_close(w.mean(0), torch.full((k,), 1 / k), atol=0.01, rtol=0)
    # Uniform on Δ_3: each w_i ~ Beta(1, 2), variance (K-1)/(K^2 (K+1)) = 1/18, P(w_i > 0.9) = 0.01
    torch.testing.assert_close(w.var(0), torch.full((k,), 1 / 18), atol=0.004, rtol=0)
    near_vertex = (w > 0.9).float().mean(0)
    assert ((near_vertex > 0.005) & (near_vertex < 0.02)).all(), near_vertex
    # every region of the simplex is visited: all 6 orderings of the coordinates are about equally frequent
    orderings = torch.unique(w.argsort(-1), dim=0, return_counts=True)[1]
    assert len(orderings) == 6 and orderings.min() > n / 6 * 0.9


def test_list_mode_cycles_and_samples():
    table = [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]
    cyc = RewardWeightTransform("list", table)
    torch.testing.assert_close(cyc.draw(4), torch.tensor(table + table[:1]))
    torch.testing.assert_close(cyc.draw(2), torch.tensor(table[1:]))
    smp = RewardWeightTransform("list", table, list_order="sample", seed=0).draw(300)
    rows = {tuple(r.tolist()) for r in smp}
    assert rows == {tuple(r) for r in table}
    table3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.2, 0.3, 0.5]]
    env = TransformedEnv(CountingSubRewardEnv(lengths=(1, 1, 1)), RewardWeightTransform("list", table3))
    td = env.rollout(2, break_when_any_done=False)  # every env resets after each step
    # envs resetting together take consecutive rows of the cycle
    torch.testing.assert_close(td["reward_weights"][:, 0], torch.tensor(table3[:3]))
    torch.testing.assert_close(td["reward_weights"][:, 1], torch.tensor([table3[3], table3[0], table3[1]]))


@pytest.mark.parametrize(
    "weights, match",
    [
        ([0.5, -0.1, 0.6], "non-negative"),
        ([0.5, float("nan"), 0.5], "finite"),
        ([0.5, float("inf"), 0.5], "finite"),
        ([0.5, 0.3, 0.1], "sum to 1"),
        ([[0.5, 0.5], [0.3, 0.3]], "sum to 1"),
    ],
)
def test_invalid_weights_raise(weights, match):
    mode = "list" if isinstance(weights[0], list) else "fixed"
    with pytest.raises(ValueError, match=match):
        RewardWeightTransform(mode, weights)


def test_wrong_number_of_objectives_raises():
    with pytest.raises(ValueError, match="wrong number of objectives"):
        RewardWeightTransform("fixed", [0.5, 0.5], num_objectives=3)
    env = TransformedEnv(CountingSubRewardEnv(), RewardWeightTransform("fixed", [0.5, 0.5]))  # env has K = 3
    with pytest.raises(ValueError, match="K=2"):
        env.reset()
    with pytest.raises(ValueError, match="unknown reward-weight mode"):
        RewardWeightTransform("uniform")
    with pytest.raises(ValueError, match="needs `weights`"):
        RewardWeightTransform("fixed")


def test_spec_declares_weights_and_reward():
    env = TransformedEnv(CountingSubRewardEnv(), RewardWeightTransform(seed=0))
    spec = env.observation_spec["reward_weights"]
    assert spec.shape == (3, 3) and spec.dtype == torch.float32
    assert env.full_reward_spec["reward"].shape == (3, 1)
    assert "sub_rewards" in env.full_reward_spec.keys()
    check_env_specs(env)


# ------------------------------------------------------------------ MO-Gymnasium through TorchRL
mo_gym = pytest.importorskip("mo_gymnasium")
from torchrl.envs.libs.gym import MOGymEnv  # noqa: E402


def test_mo_gymnasium_minecart_check_env_specs():
    env = TransformedEnv(MOGymEnv(env_name="minecart-v0"), RewardWeightTransform.for_mo_gymnasium(seed=0))
    env.append_transform(InitTracker())
    check_env_specs(env)
    assert env.full_reward_spec["sub_rewards"].shape == (3,)
    assert env.full_reward_spec["reward"].shape == (1,)
    assert env.observation_spec["reward_weights"].shape == (3,)
    td = env.rollout(20)
    expected = (td["reward_weights"] * td["next", "sub_rewards"]).sum(-1, keepdim=True)
    torch.testing.assert_close(td["next", "reward"], expected)
    assert (td["reward_weights"] == td["reward_weights"][0]).all()
    assert math.isclose(td["reward_weights"][0].sum().item(), 1.0, abs_tol=1e-6)


def test_mo_gymnasium_batched_partial_resets():
    env = TransformedEnv(
        SerialEnv(3, lambda: MOGymEnv(env_name="deep-sea-treasure-v0")),
        RewardWeightTransform.for_mo_gymnasium(seed=1),
    )
    check_env_specs(env)
    torch.manual_seed(0)
    td = env.rollout(15, break_when_any_done=False)
    w, done = td["reward_weights"], td["next", "done"].squeeze(-1)
    assert done.any(), "deep-sea-treasure episodes are short; some should end"
    for i in range(3):
        starts = episodes(done[i].tolist())
        for t in range(15):
            torch.testing.assert_close(w[i, t], w[i, starts[t]])
    torch.testing.assert_close(td["next", "reward"], (w * td["next", "sub_rewards"]).sum(-1, keepdim=True))


def test_mo_gym_wrapper_with_fixed_weights():
    from torchrl.envs.libs.gym import MOGymWrapper

    env = TransformedEnv(
        MOGymWrapper(mo_gym.make("deep-sea-treasure-v0")), RewardWeightTransform.for_mo_gymnasium("fixed", [0.8, 0.2])
    )
    check_env_specs(env)
    td = env.rollout(10)
    torch.testing.assert_close(td["next", "reward"][..., 0], td["next", "sub_rewards"] @ torch.tensor([0.8, 0.2]))
    with pytest.raises(ValueError, match="K=3"):
        TransformedEnv(
            MOGymWrapper(mo_gym.make("deep-sea-treasure-v0")),
            RewardWeightTransform.for_mo_gymnasium("fixed", [0.5, 0.25, 0.25]),
        ).reset()


def test_spiked_fraction_mixes_prioritised_weights_into_dirichlet_draws():
    from pbrl.envs.reward_weights import RewardWeightTransform

    plain = RewardWeightTransform("dirichlet", num_objectives=5, seed=3).draw(400)
    none = RewardWeightTransform("dirichlet", num_objectives=5, seed=3, spiked_fraction=0.0).draw(400)
    assert torch.equal(plain, none)  # off: exactly the Dirichlet(1) stream
    mixed = RewardWeightTransform("dirichlet", num_objectives=5, seed=3, spiked_fraction=0.5, spiked_nu=4).draw(400)
    assert torch.allclose(mixed.sum(-1), torch.ones(400))
    spiked = torch.isclose(mixed.max(-1).values, torch.tensor(0.5)) & torch.isclose(
        mixed.min(-1).values, torch.tensor(0.125)
    )
    assert 150 < int(spiked.sum()) < 250  # about half are (4, 1, 1, 1, 1) / 8, on every objective
    assert set(mixed[spiked].argmax(-1).tolist()) == set(range(5))
    with pytest.raises(ValueError, match="spiked_fraction"):
        RewardWeightTransform("dirichlet", num_objectives=5, spiked_fraction=1.5)


def test_spiked_top_draws_prompts_on_the_sweep_lines():
    """``spiked_top=[low, high]``: a spiked prompt's top weight is uniform on [low, high] and the other
    K - 1 share the rest equally (the eval sweep's lines); a range outside [0, 1] is refused."""
    from pbrl.envs.reward_weights import RewardWeightTransform

    w = RewardWeightTransform("dirichlet", num_objectives=5, seed=3, spiked_fraction=1.0, spiked_top=[0.2, 0.9]).draw(
        4000
    )
    assert torch.allclose(w.sum(-1), torch.ones(4000))
    top, k = w.max(-1)
    rest = (1 - top) / 4
    others = w.masked_fill(torch.nn.functional.one_hot(k, 5).bool(), float("nan"))
    assert torch.allclose(others.nan_to_num(0).sum(-1), 1 - top) and torch.allclose(
        torch.where(others.isnan(), rest[:, None], others), rest[:, None].expand(-1, 5)
    )
    assert 0.2 <= top.min() and top.max() <= 0.9 and top.mean().item() == pytest.approx(0.55, abs=0.01)
    assert (top > 0.8).float().mean().item() == pytest.approx(1 / 7, abs=0.02)  # uniform on [0.2, 0.9]
    assert set(k.tolist()) == set(range(5))
    for bad in ([0.9, 0.2], [0.2, 1.5], [0.5]):
        with pytest.raises(ValueError, match="spiked_top must be"):
            RewardWeightTransform("dirichlet", num_objectives=5, spiked_fraction=0.5, spiked_top=bad)


def test_dirichlet_concentration_alpha():
    """alpha < 1 puts the draws near the simplex's vertices (E[w_k^2] = (α+1)/(K(Kα+1)) by hand),
    alpha = 1 keeps the default stream, and the same seed gives the same draws without touching
    torch's global RNG."""
    k, n = 5, 20000
    for alpha in (0.3, 1.0, 3.0):
        w = RewardWeightTransform(alpha=alpha, num_objectives=k, seed=0).draw(n).double()
        assert torch.allclose(w.sum(-1), torch.ones(n, dtype=torch.float64), atol=1e-6) and (w >= 0).all()
        second_moment = (alpha + 1) / (k * (k * alpha + 1))
        assert (w**2).mean().item() == pytest.approx(second_moment, rel=0.03)
    default = RewardWeightTransform(num_objectives=k, seed=4).draw(8)
    assert torch.equal(RewardWeightTransform(alpha=1.0, num_objectives=k, seed=4).draw(8), default)
    torch.manual_seed(123)
    before = torch.rand(3)
    torch.manual_seed(123)
    a = RewardWeightTransform(alpha=0.5, num_objectives=k, seed=9).draw(16)
    assert torch.equal(torch.rand(3), before)  # the global stream is untouched
    assert torch.equal(RewardWeightTransform(alpha=0.5, num_objectives=k, seed=9).draw(16), a)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="alpha"):
            RewardWeightTransform(alpha=bad, num_objectives=k)
