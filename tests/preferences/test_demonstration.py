"""DemonstrationLearner (Eq. 1): recovery of w*, simplex, precomputed-feature loss, bad input."""

import warnings

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.modules import set_recurrent_mode

from pbrl.modules import make_actor_critic
from pbrl.preferences.demonstration import DemonstrationLearner, NoisyPolicy, demonstration_episodes
from pbrl.preferences.metrics import cosine_similarity

warnings.filterwarnings("ignore", category=UserWarning)

K, A, S = 5, 6, 8
#: Stated tolerance: cosine similarity of the estimate to w* from 16 demonstrations × 20 steps
#: (measured 0.965–0.991 over four w*; the loss is flat in some directions, so not tighter).
COSINE_TOLERANCE = 0.95
HIDDEN = 16


def w_sensitive_policy(seed=0, actor_gain=3.0, weight_input_scale=10.0, **model):
    """Small random policy whose actions depend on w: raw weight encoder, the GRU's w inputs scaled
    ×10 and the actor's gain 3 (the default init, gain 0.01, is near-uniform and w-blind)."""
    torch.manual_seed(seed)
    cfg = {
        "visual_encoder": {"name": "state_mlp"},
        "weight_encoder": {"name": "raw"},
        "recurrent": {"hidden_size": HIDDEN},
        **model,
    }
    ac = make_actor_critic(cfg, num_objectives=K, num_actions=A, state_dim=S)
    with torch.no_grad():
        torch.nn.init.orthogonal_(ac.module[1].module[0].module.weight, gain=actor_gain)
        ac.recurrent_core.gru.weight_ih_l0[:, -K:] *= weight_input_scale
    return ac.eval().requires_grad_(False)


def sample_demonstrations(ac, w_star, num=16, steps=20, seed=1):
    """Demonstrations of ``ac`` sampling under w*: observation sequences, actions ~ π(·|s_1:t; w*)."""
    g = torch.Generator().manual_seed(seed)
    td = TensorDict(
        {"state": torch.randn(num, steps, S, generator=g), "is_init": torch.zeros(num, steps, 1, dtype=torch.bool)},
        [num, steps],
    )
    td["is_init"][:, 0] = True
    td["reward_weights"] = torch.as_tensor(w_star, dtype=torch.float32).expand(num, steps, K)
    with torch.no_grad(), set_recurrent_mode(True):
        dist = ac.get_policy_operator().get_dist(td)
        torch.manual_seed(seed)
        td["action"] = dist.sample()
    return td


@pytest.fixture(scope="module")
def policy():
    return w_sensitive_policy()


@pytest.mark.parametrize("w_star", [[0.6, 0.2, 0.05, 0.05, 0.1], [0.1, 0.1, 0.05, 0.05, 0.7]])
def test_recovers_true_weights(policy, w_star):
    demos = sample_demonstrations(policy, w_star)
    learner = DemonstrationLearner(policy, num_starts=3, max_steps=150, lr=0.2, progress=False)
    est = learner.fit(demos)
    assert cosine_similarity(est.weights, w_star) > COSINE_TOLERANCE
    # On Δ_K, the average of the starts, its spread the uncertainty.
    assert np.all(est.weights >= 0) and est.weights.sum() == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(est.weights, est.samples.mean(0), atol=1e-9)
    np.testing.assert_allclose(est.std, est.samples.std(0))
    assert est.samples.shape == (3, K) and est.num_queries == 16 and est.method == "demonstration"
    # The optimum is at least as likely as w* and clearly better than the uniform start.
    batch = learner.prepare(demos)
    nll_star = float(learner.loss(torch.tensor([w_star], dtype=torch.float32), batch)[0])
    assert -est.log_likelihood <= nll_star + 0.5
    assert -est.log_likelihood < est.info["uniform_nll"] - 1.0


def test_starts_include_uniform(policy):
    starts = DemonstrationLearner(policy, num_starts=3, progress=False).start_weights()
    np.testing.assert_allclose(starts[0], np.full(K, 1 / K))
    assert starts.shape == (3, K) and np.allclose(starts.sum(1), 1)


def test_loss_is_eq1_by_hand(policy):
    """L_demo = −Σ_t log π(a_t|s_t; w), against the policy's own step-by-step log-probabilities."""
    w = [0.3, 0.3, 0.2, 0.1, 0.1]
    demos = sample_demonstrations(policy, w, num=2, steps=7)
    learner = DemonstrationLearner(policy, progress=False)
    loss = learner.loss(torch.tensor([w]), learner.prepare(demos))
    manual = 0.0
    op = policy.get_policy_operator()
    for b in range(2):
        hidden = torch.zeros(1, 1, HIDDEN)
        for t in range(7):
            step = TensorDict(
                {
                    "state": demos["state"][b, t][None],
                    "is_init": demos["is_init"][b, t][None],
                    "reward_weights": torch.tensor([w]),
                    "recurrent_state": hidden,
                },
                [1],
            )
            dist = op.get_dist(step)
            out = op(step.clone())
            hidden = out["next", "recurrent_state"]
            manual -= float(torch.log_softmax(dist.logits, -1)[0, demos["action"][b, t].argmax()])  # one-hot
    assert float(loss[0]) == pytest.approx(manual, rel=1e-5)


@pytest.mark.parametrize("encoder", ["state_mlp", "small_cnn"])
def test_precomputed_features_give_the_same_loss(encoder):
    torch.manual_seed(0)
    ac = make_actor_critic(
        {"visual_encoder": {"name": encoder}, "recurrent": {"hidden_size": 32}},
        num_objectives=K,
        num_actions=A,
        num_goals=4,
        state_dim=S,
    ).eval()
    n, t = 3, 6
    td = TensorDict({"goal": torch.randint(0, 4, (n, t)), "action": torch.randint(0, A, (n, t))}, [n, t])
    if encoder == "state_mlp":
        td["state"] = torch.randn(n, t, S)
    else:
        td["rgb"] = torch.randint(0, 256, (n, t, 64, 64, 3), dtype=torch.uint8)
    episodes = [td[0], td[1, :4], td[2]]  # unequal lengths: padding must not count
    w = torch.tensor([[0.2] * 5, [0.5, 0.1, 0.1, 0.1, 0.2]])
    fast = DemonstrationLearner(ac, progress=False)
    slow = DemonstrationLearner(ac, precompute_visual=False, progress=False)
    fast_batch, slow_batch = fast.prepare(episodes), slow.prepare(episodes)
    assert "visual_embedding" in fast_batch.keys() and "visual_embedding" not in slow_batch.keys()
    torch.testing.assert_close(fast.loss(w, fast_batch), slow.loss(w, slow_batch), rtol=1e-5, atol=1e-4)
    single = fast.loss(w, fast.prepare([td[1, :4]]))
    assert (single < fast.loss(w, fast_batch)).all()


def test_is_init_from_done_and_first_step():
    td = TensorDict(
        {
            "state": torch.randn(5, S),
            "action": torch.zeros(5, dtype=torch.long),
            ("next", "done"): torch.tensor([[False], [True], [False], [False], [False]]),
        },
        [5],
    )
    (ep,) = demonstration_episodes(td)
    assert ep["is_init"].reshape(-1).tolist() == [True, False, True, False, False]


def test_bad_input(policy):
    learner = DemonstrationLearner(policy, progress=False)
    good = sample_demonstrations(policy, [0.2] * 5, num=1, steps=4)[0]
    with pytest.raises(ValueError, match="empty dataset"):
        learner.fit([])
    with pytest.raises(ValueError, match="no time steps"):
        learner.fit(good[:0])
    with pytest.raises(ValueError, match=r"K=3 objectives .* policy has K=5"):
        learner.fit(good.clone().set("reward_weights", torch.full((4, 3), 1 / 3)))
    nan = good.clone()
    nan["state"][2, 0] = float("nan")
    with pytest.raises(ValueError, match=r"'state' has non-finite values .* step 2"):
        learner.fit(nan)
    with pytest.raises(ValueError, match=r"actions outside \[0, 6\)"):
        learner.fit(good.clone().set("action", torch.full((4,), 7)))
    with pytest.raises(ValueError, match=r"lacks \['state'\].*another task or observation mode"):
        learner.fit(good.exclude("state").set("rgb", torch.zeros(4, 64, 64, 3, dtype=torch.uint8)))
    with pytest.raises(TypeError, match="not a TensorDict"):
        learner.fit([{"state": 1}])


def test_objectnav_demonstration_for_a_fleenav_policy_and_back():
    torch.manual_seed(0)
    with_goal = make_actor_critic(
        {"visual_encoder": {"name": "state_mlp"}}, num_objectives=K, num_actions=A, num_goals=4, state_dim=S
    )
    flee_demo = TensorDict(
        {
            "state": torch.randn(3, S),
            "action": torch.zeros(3, dtype=torch.long),
            "reward_weights": torch.full((3, 3), 1 / 3),
        },
        [3],
    )
    with pytest.raises(ValueError, match=r"lacks \['goal'\]"):
        DemonstrationLearner(with_goal, progress=False).fit(flee_demo)


def test_noisy_policy_replaces_a_fraction_of_actions():
    class Constant:
        def __call__(self, td):
            return td.set("action", torch.zeros(td.shape, dtype=torch.long))

    noisy = NoisyPolicy(Constant(), A, 0.3, seed=0)
    td = noisy(TensorDict({}, [4000]))
    changed = (td["action"] != 0).float().mean().item()
    assert changed == pytest.approx(0.3 * 5 / 6, abs=0.03)
    with pytest.raises(ValueError, match="action_noise"):
        NoisyPolicy(Constant(), A, 1.5)
