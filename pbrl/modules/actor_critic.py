"""The promptable recurrent actor-critic (paper Fig. 2), assembled from a model config.

Data flow, as TensorDict keys (defaults; observation keys are configurable under ``keys``)::

    rgb [..., H, W, 3] (+ depth) | state [..., S]
        → visual encoder                       → visual_features  [..., C, 7, 7] | [..., D]
    visual_features (+ goal [...])
        → goal fusion (EmbCLIP)                → visual_embedding [..., 1568]
    reward_weights [..., K]
        → weight encoder (codebook/lookup/raw) → weight_embedding [..., E]
    [visual_embedding, weight_embedding]       → policy_input     [..., 1568 + E]
    policy_input, recurrent_state, is_init
        → GRU (TorchRL GRUModule, 512)         → recurrent_output [..., 512], ("next", recurrent_state)
    recurrent_output (+ reward_weights: weight_gated head) → actor head → logits [..., A] → action (+ log-prob)
    recurrent_output → critic head          → state_value [..., 1] (or [..., 1 + K]: per objective)

Trunk, actor and critic form a TorchRL :class:`~torchrl.modules.ActorValueOperator` (the trunk is
shared, as in the paper's AllenAct actor-critic): ``get_policy_operator()`` is the policy for a
collector, ``get_value_operator()`` the critic for GAE / ``ClipPPOLoss``.

Recurrence follows TorchRL's conventions: the env needs ``is_init`` (``InitTracker``) and the
recurrent-state primer (:meth:`PromptableActorCritic.recurrent_state_primer`, or TorchRL's
``get_primers_from_module``); the hidden state is zeroed wherever ``is_init`` is true; training on
``[batch, time]`` data runs under ``with torchrl.modules.set_recurrent_mode(True):``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Categorical as CategoricalSpec
from torchrl.data import Composite, OneHot, TensorSpec
from torchrl.modules import (
    ActorValueOperator,
    GRUModule,
    OneHotCategorical,
    ProbabilisticActor,
    SafeProbabilisticTensorDictSequential,
    ValueOperator,
)

from pbrl.modules.goal_fusion import EmbCLIPGoalFusion, VectorGoalFusion
from pbrl.modules.visual_encoders import make_visual_encoder
from pbrl.modules.weight_encoders import make_weight_encoder, standardized_weights

__all__ = [
    "DEFAULT_MODEL_CONFIG",
    "PromptableActorCritic",
    "WeightGatedHead",
    "make_actor_critic",
    "resolve_model_config",
]

#: The model config and its defaults (the paper's architecture with the CPU-sized visual encoder).
DEFAULT_MODEL_CONFIG: dict = {
    # name: clip_rn50 | small_cnn | state_mlp; other entries go to that encoder's constructor.
    "visual_encoder": {"name": "small_cnn"},
    # enabled: "auto" (use a goal iff the observation spec has one / num_goals is given), true, false.
    "goal": {"enabled": "auto", "num_goals": None, "embedding_dim": 32},
    "fusion": {"hidden_channels": 128, "out_channels": 32},
    # name: codebook | lookup | raw; other entries go to that encoder's constructor.
    "weight_encoder": {"name": "codebook"},
    # How w meets the observation before the GRU: "concat" (the paper's Fig. 2: [visual, weight]
    # embeddings side by side) or "film" (also scale and shift the visual embedding by a linear map
    # of the weight embedding, zero at init, so that w can gate which features the policy acts on).
    "weight_conditioning": "concat",
    # The critic head: "scalar" (the paper: V(s, w) of the scalarised return) or "per_objective"
    # (1 + K values, the task reward's and each objective's return under the policy for w, so that
    # V(s, w) = V_task + Σ_k w_k V_k is exact in w; ``pbrl.training.ppo.objective_rewards``).
    "critic": "scalar",
    "recurrent": {"hidden_size": 512, "num_layers": 1, "recurrent_backend": "pad"},
    # Write the intermediate features (visual_features, visual_embedding, ...) into the tensordict.
    # Off by default: a rollout would store 2048×7×7 floats per frame for CLIP.
    "keep_intermediate": False,
    # Used when no action spec is given: number of actions and their encoding (one_hot | categorical).
    "num_actions": None,
    "action_encoding": "one_hot",
    # The actor head: "linear" (the paper: one linear layer on the GRU output) or "weight_gated" (also
    # Σ_k ŵ_k L_k(h), one zero-initialised linear map per objective gated by the standardised weight
    # ŵ = (w − 1/K)/σ_K: a direct path from w to the logits, zero under uniform w).
    "actor_head": "linear",
    # Initial actor logits (the head's bias), one per action; null = zeros (a uniform first policy).
    # A negative entry for Done keeps early random Dones from ending episodes before anything is learnt.
    "initial_action_logits": None,
    "keys": {
        "rgb": "rgb",
        "depth": "depth",
        "state": "state",
        "goal": "goal",
        "reward_weights": "reward_weights",
        "action": "action",
    },
}

_OPEN_SECTIONS = ("visual_encoder", "weight_encoder")  # checked against the named class's options


def resolve_model_config(cfg: Mapping | None = None) -> dict:
    """Merge ``cfg`` (dict or OmegaConf) over :data:`DEFAULT_MODEL_CONFIG`; unknown keys raise ``ValueError``."""
    if cfg is None:
        cfg = {}
    if isinstance(cfg, Mapping):  # a DictConfig too
        from pbrl.configs import to_plain

        cfg = to_plain(cfg)
    if not isinstance(cfg, Mapping):
        raise ValueError(f"model config must be a mapping, got {type(cfg).__name__}")
    merged = copy.deepcopy(DEFAULT_MODEL_CONFIG)
    unknown = set(cfg) - set(merged)
    if unknown:
        raise ValueError(f"unknown model config entries {sorted(unknown)}; valid: {sorted(merged)}")
    for key, value in cfg.items():
        if isinstance(merged[key], dict):
            if not isinstance(value, Mapping):
                raise ValueError(f"model config entry {key!r} must be a mapping, got {value!r}")
            if key in _OPEN_SECTIONS and "name" in value and value["name"] != merged[key]["name"]:
                merged[key] = {}  # another encoder: its options replace the default encoder's
            elif key not in _OPEN_SECTIONS:
                bad = set(value) - set(merged[key])
                if bad:
                    raise ValueError(
                        f"unknown entries {sorted(bad)} in model config {key!r}; valid: {sorted(merged[key])}"
                    )
            merged[key].update(value)
        else:
            merged[key] = value
    for key in _OPEN_SECTIONS:
        if "name" not in merged[key]:
            raise ValueError(f"model config {key!r} needs a 'name'")
    return merged


class Concatenate(nn.Module):
    """Concatenate its inputs along the last dimension (the policy input of Fig. 2)."""

    def forward(self, *tensors: torch.Tensor) -> torch.Tensor:
        return torch.cat(tensors, dim=-1)


class FiLMConcatenate(nn.Module):
    """``[v · (1 + γ(e)) + β(e), e]``: feature-wise linear modulation of the visual embedding ``v`` by
    the weight embedding ``e`` (Perez et al., 2018), then the concatenation of Fig. 2. γ and β start
    at zero, so the initial network is the paper's."""

    def __init__(self, visual_features: int, weight_features: int):
        super().__init__()
        self.film = nn.Linear(weight_features, 2 * visual_features)
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)

    def forward(self, visual: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        gamma, beta = self.film(weight).chunk(2, dim=-1)
        return torch.cat([visual * (1.0 + gamma) + beta, weight], dim=-1)


class WeightGatedHead(nn.Module):
    """Logits ``L_0(h) + Σ_k ŵ_k L_k(h)`` with ``ŵ = (w − 1/K)/σ_K`` (the standardised prompt): beside the
    shared linear head, one linear map of the GRU output per objective, scaled by how far w puts that
    objective above or below uniform. The per-objective maps start at zero (the paper's head at init),
    so a prompt can steer the action without passing through the GRU; differentiable in w."""

    def __init__(self, hidden: int, num_objectives: int, num_actions: int):
        super().__init__()
        self.shared = nn.Linear(hidden, num_actions)
        self.gated = nn.Linear(hidden, num_objectives * num_actions, bias=False)
        nn.init.zeros_(self.gated.weight)
        self.num_objectives, self.num_actions = int(num_objectives), int(num_actions)

    def forward(self, hidden: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        w_hat = standardized_weights(weights.to(hidden.dtype), self.num_objectives)
        per_objective = self.gated(hidden).unflatten(-1, (self.num_objectives, self.num_actions))
        return self.shared(hidden) + (w_hat.unsqueeze(-1) * per_objective).sum(-2)


class PromptableActorCritic(ActorValueOperator):
    """Shared trunk (encoders + GRU) with actor and critic heads; see the module docstring for keys."""

    def __init__(self, trunk: TensorDictSequential, actor: ProbabilisticActor, critic: ValueOperator, config: dict):
        super().__init__(trunk, actor, critic)
        self.config = config

    # The trunk's stages, in the order of Fig. 2.
    @property
    def trunk(self) -> TensorDictSequential:
        return self.module[0]

    @property
    def visual_encoder(self) -> TensorDictModule:
        """``rgb`` / ``state`` → ``visual_features``."""
        return self.trunk.module[0]

    @property
    def goal_fusion(self) -> TensorDictModule:
        """``visual_features`` (+ ``goal``) → ``visual_embedding``."""
        return self.trunk.module[1]

    @property
    def weight_encoder(self) -> TensorDictModule:
        """``reward_weights`` → ``weight_embedding``."""
        return self.trunk.module[2]

    @property
    def recurrent_core(self) -> GRUModule:
        """The GRU (a TorchRL ``GRUModule``): ``policy_input``, ``recurrent_state``, ``is_init`` → ``recurrent_output``."""
        return self.trunk.module[4]

    def get_observation_operator(self) -> TensorDictSequential:
        """Visual encoder + goal fusion: everything that does not depend on ``reward_weights``."""
        return TensorDictSequential(self.visual_encoder, self.goal_fusion)

    def get_weight_conditioned_policy_operator(self) -> SafeProbabilisticTensorDictSequential:
        """Policy from precomputed ``visual_embedding``: weight encoder → GRU → actor.

        For demonstration-based weight inference (Sec. 3.3): the visual features of a demonstration
        are computed once with :meth:`get_observation_operator`; only this part is re-run per
        optimisation step over ``w``.
        """
        concat = self.trunk.module[3]
        return SafeProbabilisticTensorDictSequential(
            self.weight_encoder, concat, self.recurrent_core, *self.module[1].module
        )

    def recurrent_state_primer(self):
        """``TensorDictPrimer`` to append to the env so ``recurrent_state`` exists in its specs (zeros at reset)."""
        return self.recurrent_core.make_tensordict_primer()


def _spec_leaf(spec: TensorSpec | None, key) -> TensorSpec | None:
    if spec is None:
        return None
    if isinstance(spec, Composite):
        return spec[key] if key in spec.keys(True, True) else None
    return spec


def _num_goals_from_spec(spec: TensorSpec) -> int:
    if isinstance(spec, (CategoricalSpec, OneHot)):
        return int(spec.space.n)
    high = getattr(getattr(spec, "space", None), "high", None)
    if high is not None:
        return int(torch.as_tensor(high).max().item()) + 1
    raise ValueError(f"cannot tell the number of goal categories from spec {type(spec).__name__}; set goal.num_goals")


def make_actor_critic(
    cfg: Mapping | None = None,
    observation_spec: Composite | None = None,
    action_spec: TensorSpec | None = None,
    *,
    num_objectives: int | None = None,
    num_actions: int | None = None,
    num_goals: int | None = None,
    state_dim: int | None = None,
) -> PromptableActorCritic:
    """Build the promptable actor-critic from a model config and the env's specs (or explicit sizes).

    Sizes come from ``observation_spec`` (K from ``reward_weights``, goal categories from ``goal``,
    S from ``state``) and ``action_spec`` (number of actions and their encoding); the keyword
    arguments override or replace them.
    """
    config = resolve_model_config(cfg)
    keys = config["keys"]

    # -- sizes
    if num_objectives is None:
        w_spec = _spec_leaf(observation_spec, keys["reward_weights"])
        if w_spec is None:
            raise ValueError(f"pass num_objectives or an observation_spec with {keys['reward_weights']!r}")
        num_objectives = int(w_spec.shape[-1])
    goal_cfg = config["goal"]
    goal_spec = _spec_leaf(observation_spec, keys["goal"])
    num_goals = num_goals if num_goals is not None else goal_cfg["num_goals"]
    if num_goals is None and goal_spec is not None:
        num_goals = _num_goals_from_spec(goal_spec)
    enabled = goal_cfg["enabled"]
    if enabled not in ("auto", True, False):
        raise ValueError(f"goal.enabled must be 'auto', true or false, got {enabled!r}")
    use_goal = bool(num_goals) if enabled == "auto" else bool(enabled)
    if use_goal and not num_goals:
        raise ValueError("goal.enabled is true but the number of goal categories is unknown: set goal.num_goals")

    action_spec = _spec_leaf(action_spec, keys["action"])
    if action_spec is None:
        num_actions = num_actions if num_actions is not None else config["num_actions"]
        if num_actions is None:
            raise ValueError("pass an action_spec or num_actions (or set num_actions in the model config)")
        encodings = {"one_hot": OneHot, "categorical": CategoricalSpec}
        if config["action_encoding"] not in encodings:
            raise ValueError(f"unknown action_encoding {config['action_encoding']!r}; valid: {sorted(encodings)}")
        action_spec = encodings[config["action_encoding"]](int(num_actions))
    if isinstance(action_spec, OneHot):
        distribution_class = OneHotCategorical
    elif isinstance(action_spec, CategoricalSpec):
        distribution_class = torch.distributions.Categorical
    else:
        raise ValueError(
            f"the promptable policy needs a discrete action spec (OneHot or Categorical), got {type(action_spec).__name__}"
        )
    num_actions = int(action_spec.space.n)

    # -- visual encoder
    enc_cfg = dict(config["visual_encoder"])
    enc_name = enc_cfg.pop("name")
    if enc_name == "state_mlp":
        if state_dim is None:
            s_spec = _spec_leaf(observation_spec, keys["state"])
            if s_spec is None:
                raise ValueError(
                    f"visual_encoder 'state_mlp' needs state_dim or an observation_spec with {keys['state']!r}"
                )
            state_dim = int(s_spec.shape[-1])
        enc_cfg.setdefault("in_features", state_dim)
        encoder_in_keys = [keys["state"]]
    else:
        encoder_in_keys = [keys["rgb"]] + ([keys["depth"]] if enc_cfg.get("use_depth") else [])
    encoder = make_visual_encoder(enc_name, **enc_cfg)
    visual = TensorDictModule(encoder, in_keys=encoder_in_keys, out_keys=["visual_features"])

    # -- goal fusion
    fusion_in_keys = ["visual_features"] + ([keys["goal"]] if use_goal else [])
    if len(encoder.output_shape) == 3:
        channels, h, w = encoder.output_shape
        fusion = EmbCLIPGoalFusion(
            channels,
            grid=(h, w),
            num_goals=num_goals,
            use_goal=use_goal,
            goal_dim=goal_cfg["embedding_dim"],
            **config["fusion"],
        )
    else:
        fusion = VectorGoalFusion(
            encoder.output_shape[0], num_goals=num_goals, use_goal=use_goal, goal_dim=goal_cfg["embedding_dim"]
        )
    fused = TensorDictModule(fusion, in_keys=fusion_in_keys, out_keys=["visual_embedding"])

    # -- reward-weight encoder
    w_cfg = dict(config["weight_encoder"])
    weight_encoder = make_weight_encoder(w_cfg.pop("name"), num_objectives, **w_cfg)
    weights = TensorDictModule(weight_encoder, in_keys=[keys["reward_weights"]], out_keys=["weight_embedding"])

    conditioning = config["weight_conditioning"]
    if conditioning == "concat":
        joiner = Concatenate()
    elif conditioning == "film":
        if weight_encoder.out_features == 0:
            raise ValueError("model.weight_conditioning 'film' needs a weight encoder (not 'none'); use 'concat'")
        joiner = FiLMConcatenate(fusion.out_features, weight_encoder.out_features)
    else:
        raise ValueError(f"model.weight_conditioning must be 'concat' or 'film', got {conditioning!r}")
    concat = TensorDictModule(joiner, in_keys=["visual_embedding", "weight_embedding"], out_keys=["policy_input"])

    # -- recurrent core
    rec = config["recurrent"]
    gru = GRUModule(
        input_size=fusion.out_features + weight_encoder.out_features,
        hidden_size=rec["hidden_size"],
        num_layers=rec["num_layers"],
        recurrent_backend=rec["recurrent_backend"],
        in_keys=["policy_input", "recurrent_state", "is_init"],
        out_keys=["recurrent_output", ("next", "recurrent_state")],
    )
    selected = None if config["keep_intermediate"] else ["recurrent_output", ("next", "recurrent_state")]
    trunk = TensorDictSequential(visual, fused, weights, concat, gru, selected_out_keys=selected)

    # -- heads (orthogonal init: small actor gain for a near-uniform initial policy)
    if config["actor_head"] == "linear":
        actor_head = actor_linear = nn.Linear(rec["hidden_size"], num_actions)
        actor_in_keys = ["recurrent_output"]
    elif config["actor_head"] == "weight_gated":
        actor_head = WeightGatedHead(rec["hidden_size"], num_objectives, num_actions)
        actor_linear = actor_head.shared
        actor_in_keys = ["recurrent_output", keys["reward_weights"]]
    else:
        raise ValueError(f"model.actor_head must be 'linear' or 'weight_gated', got {config['actor_head']!r}")
    nn.init.orthogonal_(actor_linear.weight, gain=0.01)
    nn.init.zeros_(actor_linear.bias)
    if config["initial_action_logits"] is not None:
        logits = [float(x) for x in config["initial_action_logits"]]
        if len(logits) != num_actions:
            raise ValueError(f"model.initial_action_logits needs {num_actions} numbers (one per action), got {logits}")
        with torch.no_grad():
            actor_linear.bias.copy_(torch.tensor(logits))
    if config["critic"] not in ("scalar", "per_objective"):
        raise ValueError(f"model.critic must be 'scalar' or 'per_objective', got {config['critic']!r}")
    value_outputs = 1 if config["critic"] == "scalar" else 1 + num_objectives
    critic_linear = nn.Linear(rec["hidden_size"], value_outputs)
    nn.init.orthogonal_(critic_linear.weight, gain=1.0)
    nn.init.zeros_(critic_linear.bias)
    actor = ProbabilisticActor(
        TensorDictModule(actor_head, in_keys=actor_in_keys, out_keys=["logits"]),
        in_keys=["logits"],
        out_keys=[keys["action"]],
        spec=action_spec,
        distribution_class=distribution_class,
        return_log_prob=True,
    )
    critic = ValueOperator(critic_linear, in_keys=["recurrent_output"], out_keys=["state_value"])

    config = copy.deepcopy(config)
    config["resolved"] = {
        "num_objectives": num_objectives,
        "num_actions": num_actions,
        "num_goals": num_goals if use_goal else None,
        "visual_embedding": fusion.out_features,
        "weight_embedding": weight_encoder.out_features,
        "value_outputs": value_outputs,
    }
    return PromptableActorCritic(trunk, actor, critic, config)
