"""Promptable actor-critic: keys and shapes, promptability in w, GRU resets, config errors, env specs."""

import warnings

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, OneHot
from torchrl.modules import set_recurrent_mode

from pbrl.modules import make_actor_critic
from pbrl.modules.actor_critic import WeightGatedHead

warnings.filterwarnings("ignore", category=UserWarning)

K, A, G = 5, 6, 16


def obs(batch, size=64, k=K, goal=True, is_init=True):
    batch = tuple(batch)
    td = TensorDict(
        {
            "rgb": torch.randint(0, 256, (*batch, size, size, 3), dtype=torch.uint8),
            "reward_weights": torch.distributions.Dirichlet(torch.ones(k)).sample(batch),
            "is_init": torch.full((*batch, 1), is_init),
        },
        batch,
    )
    if goal:
        td["goal"] = torch.randint(0, G, batch)
    return td


@pytest.fixture(scope="module")
def small_model():
    torch.manual_seed(0)
    return make_actor_critic({"keep_intermediate": True}, num_objectives=K, num_actions=A, num_goals=G)


def test_keys_and_shapes(small_model):
    policy, value = small_model.get_policy_operator(), small_model.get_value_operator()
    out = policy(obs([3]))
    assert out["visual_features"].shape == (3, 256, 7, 7)
    assert out["visual_embedding"].shape == (3, 1568)
    assert out["weight_embedding"].shape == (3, K * 12)
    assert out["policy_input"].shape == (3, 1568 + K * 12)
    assert out["recurrent_output"].shape == (3, 512)
    assert out["next", "recurrent_state"].shape == (3, 1, 512)
    assert out["logits"].shape == (3, A) and out["action"].shape == (3, A)  # one-hot actions
    assert (out["action"].sum(-1) == 1).all() and out["action_log_prob"].shape == (3,)
    assert value(obs([3]))["state_value"].shape == (3, 1)
    assert small_model.config["resolved"]["num_goals"] == G


def test_intermediate_features_are_dropped_by_default():
    model = make_actor_critic(None, num_objectives=K, num_actions=A, num_goals=G)
    out = model.get_policy_operator()(obs([2]))
    assert {"action", "action_log_prob", "logits", "recurrent_output", ("next", "recurrent_state")} <= set(
        out.keys(True, True)
    )
    assert not {"visual_features", "visual_embedding", "weight_embedding", "policy_input"} & set(out.keys())


def test_weight_conditioned_policy_reuses_visual_embedding(small_model):
    td = obs([3])
    full = small_model.get_policy_operator()(td.clone())
    embedded = small_model.get_observation_operator()(td.clone())
    assert embedded["visual_embedding"].shape == (3, 1568)
    again = small_model.get_weight_conditioned_policy_operator()(embedded.exclude("rgb", "visual_features"))
    torch.testing.assert_close(again["logits"], full["logits"])


@pytest.mark.parametrize("encoder", ["codebook", "lookup", "raw"])
def test_action_distribution_depends_on_reward_weights(encoder):
    torch.manual_seed(0)
    model = make_actor_critic({"weight_encoder": {"name": encoder}}, num_objectives=K, num_actions=A, num_goals=G)
    policy = model.get_policy_operator()
    td = obs([1]).expand(2).clone()
    w = torch.tensor([[0.6, 0.1, 0.1, 0.1, 0.1], [0.0, 0.0, 0.2, 0.0, 0.8]], requires_grad=True)
    td["reward_weights"] = w
    probs = policy.get_dist(td).probs
    assert (probs[0] - probs[1]).abs().max() > 1e-6  # same observation, different w → different policy
    probs[:, 0].log().sum().backward()
    assert w.grad is not None and w.grad.abs().sum() > 0


def test_weight_gated_head_is_the_linear_head_at_uniform_w_and_steers_by_w():
    """logits = L_0(h) + Σ_k ŵ_k L_k(h), ŵ = (w − 1/K)/σ_K: a hand computation of the gated term."""
    torch.manual_seed(0)
    cfg = {"visual_encoder": {"name": "state_mlp"}, "actor_head": "weight_gated"}
    model = make_actor_critic(cfg, num_objectives=K, num_actions=A, state_dim=7, num_goals=None)
    (head,) = [m for m in model.modules() if isinstance(m, WeightGatedHead)]
    assert head.gated.weight.abs().max() == 0  # zero-initialised: the paper's head at first
    with torch.no_grad():
        head.gated.weight.normal_()
    h = torch.randn(2, 512)
    uniform = torch.full((2, K), 1.0 / K)
    torch.testing.assert_close(head(h, uniform), head.shared(h))  # ŵ = 0
    w = torch.tensor([[0.5, 0.125, 0.125, 0.125, 0.125], [0.0, 0.0, 0.2, 0.0, 0.8]], requires_grad=True)
    sigma = ((K - 1) / (K * K * (K + 1))) ** 0.5
    w_hat = (w - 1.0 / K) / sigma
    gated = head.gated.weight.view(K, A, 512)
    expected = head.shared(h) + torch.einsum("bk,kah,bh->ba", w_hat, gated, h)
    got = head(h, w)
    torch.testing.assert_close(got, expected, rtol=1e-4, atol=1e-4)
    got[:, 0].sum().backward()
    assert w.grad is not None and w.grad.abs().sum() > 0  # differentiable in w (demonstration inference)
    td = TensorDict(
        {"state": torch.randn(2, 7), "reward_weights": w.detach(), "is_init": torch.ones(2, 1, dtype=torch.bool)},
        [2],
    )
    assert model.get_policy_operator()(td)["logits"].shape == (2, A)


def test_recurrent_state_resets_at_episode_start(small_model):
    policy = small_model.get_policy_operator()
    first = policy(obs([2]))
    second_obs = obs([2], is_init=False)
    second_obs["recurrent_state"] = first["next", "recurrent_state"]
    carried = policy(second_obs.clone())["recurrent_output"]
    fresh_obs = second_obs.clone()
    fresh_obs["is_init"] = torch.ones(2, 1, dtype=torch.bool)  # new episode: the carried state must be ignored
    restarted = policy(fresh_obs)["recurrent_output"]
    no_state = second_obs.exclude("recurrent_state")
    no_state["is_init"] = torch.ones(2, 1, dtype=torch.bool)
    torch.testing.assert_close(restarted, policy(no_state)["recurrent_output"])
    assert not torch.allclose(carried, restarted)


def test_recurrent_mode_matches_step_by_step(small_model):
    policy = small_model.get_policy_operator()
    seq = obs([2, 4], is_init=False)
    seq["is_init"][:, 0] = True
    seq["is_init"][0, 2] = True  # env 0 starts a new episode at t = 2
    with set_recurrent_mode(True):
        together = policy(seq.clone())["recurrent_output"]
    state = None
    steps = []
    for t in range(4):
        td = seq[:, t].clone()
        if state is not None:
            td["recurrent_state"] = state
        out = policy(td)
        state = out["next", "recurrent_state"]
        steps.append(out["recurrent_output"])
    torch.testing.assert_close(together, torch.stack(steps, 1), atol=1e-5, rtol=1e-4)


def test_sizes_from_specs_objectnav_and_fleenav():
    spec = Composite(
        rgb=Bounded(0, 255, shape=(4, 64, 64, 3), dtype=torch.uint8),
        goal=Categorical(G, shape=(4,)),
        reward_weights=Bounded(0.0, 1.0, shape=(4, K)),
        shape=(4,),
    )
    objectnav = make_actor_critic(
        OmegaConf.create({"weight_encoder": {"name": "lookup"}}), spec, OneHot(A, shape=(4, A))
    )
    assert objectnav.config["resolved"] == {
        "num_objectives": K,
        "num_actions": A,
        "num_goals": G,
        "visual_embedding": 1568,
        "weight_embedding": K * 12,
        "value_outputs": 1,
    }
    fleenav_spec = spec.clone()
    del fleenav_spec["goal"]
    fleenav = make_actor_critic(None, fleenav_spec, Categorical(A, shape=(4,)), num_objectives=3)
    assert fleenav.config["resolved"]["num_goals"] is None
    out = fleenav.get_observation_operator()(obs([4], k=3, goal=False))
    assert out["visual_embedding"].shape == (4, 1568)
    out = fleenav.get_policy_operator()(obs([4], k=3, goal=False))
    assert out["action"].shape == (4,) and out["action"].dtype == torch.int64  # categorical actions


@pytest.mark.parametrize(
    "cfg, match",
    [
        (
            {"visual_encoder": {"name": "vit_b16"}},
            "unknown visual encoder 'vit_b16'; valid names: clip_rn50, small_cnn, state_mlp",
        ),
        (
            {"weight_encoder": {"name": "film"}},
            "unknown weight encoder 'film'; valid names: codebook, lookup, none, raw",
        ),
        ({"policy": {}}, "unknown model config entries"),
        ({"recurrent": {"hidden": 256}}, "unknown entries"),
        ({"weight_encoder": {"name": "codebook", "n_codes": 3}}, "no option"),
        ({"goal": {"enabled": True, "num_goals": None}}, "number of goal categories"),
        ({"actor_head": "mixture"}, "model.actor_head must be 'linear' or 'weight_gated'"),
    ],
)
def test_config_errors(cfg, match):
    with pytest.raises(ValueError, match=match):
        make_actor_critic(cfg, num_objectives=K, num_actions=A)


def test_missing_sizes_are_errors():
    with pytest.raises(ValueError, match="num_objectives"):
        make_actor_critic(None, num_actions=A)
    with pytest.raises(ValueError, match="num_actions"):
        make_actor_critic(None, num_objectives=K)


def test_clip_rn50_policy_at_224():
    torch.manual_seed(0)
    model = make_actor_critic(
        {"visual_encoder": {"name": "clip_rn50"}, "keep_intermediate": True},
        num_objectives=K,
        num_actions=A,
        num_goals=G,
    )
    out = model.get_policy_operator()(obs([1], size=224))
    assert out["visual_features"].shape == (1, 2048, 7, 7)
    assert out["visual_embedding"].shape == (1, 1568) and out["logits"].shape == (1, A)
    encoder = model.visual_encoder.module
    trainable = {n for n, p in model.named_parameters() if p.requires_grad}
    assert not any(p.requires_grad for p in encoder.parameters())
    assert trainable and all("trunk" not in n for n in trainable)


mo_gym = pytest.importorskip("mo_gymnasium")


def test_rollout_on_mo_gymnasium_with_transform_and_primer():
    from torchrl.envs import Compose, InitTracker, TransformedEnv
    from torchrl.envs.libs.gym import MOGymEnv
    from torchrl.envs.utils import check_env_specs

    from pbrl.envs.reward_weights import RewardWeightTransform

    env = TransformedEnv(
        MOGymEnv(env_name="minecart-v0"),
        Compose(RewardWeightTransform.for_mo_gymnasium(seed=0), InitTracker()),
    )
    torch.manual_seed(0)
    model = make_actor_critic(
        {
            "visual_encoder": {"name": "state_mlp", "hidden": [64]},
            "keys": {"state": "observation"},
            "recurrent": {"hidden_size": 64},
        },
        env.observation_spec,
        env.action_spec,
    )
    env.append_transform(model.recurrent_state_primer())
    check_env_specs(env)
    td = env.rollout(8, model.get_policy_operator())
    assert td["action"].shape == (8, 6) and td["logits"].shape == (8, 6)
    torch.testing.assert_close(td["recurrent_state"][1:], td["next", "recurrent_state"][:-1])
    assert td["is_init"][0].all() and not td["is_init"][1:].any()
    with set_recurrent_mode(True):
        values = model.get_value_operator()(td.clone())["state_value"]
    assert values.shape == (8, 1)


def test_ppo_loss_on_collected_mo_gymnasium_batch():
    """The actor and critic plug into TorchRL's collector, GAE and ClipPPOLoss (recurrent mode)."""
    from torchrl.collectors import Collector
    from torchrl.envs import Compose, InitTracker, TransformedEnv
    from torchrl.envs.libs.gym import MOGymEnv
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE

    from pbrl.envs.reward_weights import RewardWeightTransform

    env = TransformedEnv(
        MOGymEnv(env_name="minecart-v0"), Compose(RewardWeightTransform.for_mo_gymnasium(seed=0), InitTracker())
    )
    torch.manual_seed(0)
    model = make_actor_critic(
        {
            "visual_encoder": {"name": "state_mlp", "hidden": [32]},
            "keys": {"state": "observation"},
            "recurrent": {"hidden_size": 32},
        },
        env.observation_spec,
        env.action_spec,
    )
    env.append_transform(model.recurrent_state_primer())
    policy, value = model.get_policy_operator(), model.get_value_operator()
    collector = Collector(env, policy, frames_per_batch=16, total_frames=16)
    data = next(iter(collector)).unsqueeze(0)
    collector.shutdown()
    loss = ClipPPOLoss(policy, value, clip_epsilon=0.1, entropy_coeff=0.01)
    with set_recurrent_mode(True):
        # shifted=True: TorchRL's default GAE path vmaps the critic over (t, t+1), which GRUModule's
        # pad backend (data-dependent split on is_init) does not support.
        GAE(gamma=0.99, lmbda=0.95, value_network=value, shifted=True)(data)
        losses = loss(data)
    total = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
    total.backward()
    grads = [p.grad for p in model.weight_encoder.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
