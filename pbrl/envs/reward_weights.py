"""Per-episode reward weights and scalarised reward (paper Sec. 3.2, "Reward Weight Encoder").

The promptable policy is trained on r^w = wᵀr with a fresh w ~ Uniform(Δ_K) = Dirichlet(1) drawn for
every episode and kept for its whole length. :class:`RewardWeightTransform` is that piece of the
MDP: it owns w, shows it to the policy as the observation ``reward_weights``, and turns the
environment's vector of sub-rewards into the scalar ``reward`` that PPO sees.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.transforms import Transform
from torchrl.envs.transforms.utils import _get_reset

from pbrl.modules.simplex import check_reward_weights

__all__ = ["RewardWeightTransform"]


class RewardWeightTransform(Transform):
    """Draw ``w ∈ Δ_K`` per env at each reset; write ``reward = w·sub_rewards + task_reward`` at each step.

    Reset: for every env whose episode (re)starts — all of them, or those flagged by the partial-reset
    mask ``_reset`` — a new ``w`` is drawn; the others keep theirs. ``w`` is written as the
    observation ``weights_key`` (float32, ``[*batch, K]``, declared in the observation spec).

    Step: ``w`` is read from the time-``t`` tensordict (it is an observation, so ``step_mdp`` carries
    it; the weights drawn at the last reset are used when it is absent, e.g. ``env.rand_step()``),
    copied to ``next`` so it stays constant within the episode, and the scalar reward
    ``(w * sub_rewards).sum(-1, keepdim=True) + task_reward`` (``[*batch, 1]``) is written to
    ``reward_key`` (declared in the reward spec). ``sub_rewards`` is kept.

    Args:
        mode: how ``w`` is drawn. ``"dirichlet"``: uniform on Δ_K (Dirichlet(1)), through this
            transform's own ``torch.Generator``. ``"fixed"``: always ``weights`` (shape ``[K]``).
            ``"list"``: one of the rows of ``weights`` (shape ``[N, K]``), in order (``list_order=
            "cycle"``, envs resetting together take consecutive rows) or at random (``"sample"``).
        weights: the weight vector(s) for ``"fixed"`` / ``"list"``; each must lie on Δ_K
            (``ValueError`` otherwise).

    Keyword Args:
        num_objectives: K. Defaults to the last dimension of the sub-reward spec of the parent env.
        list_order: ``"cycle"`` or ``"sample"`` (``"list"`` mode only).
        seed: seed of the generator. ``None`` derives one from torch's global RNG at the first draw,
            so ``torch.manual_seed`` before the first reset makes draws reproducible — and distinct
            across the workers of a ``ParallelEnv``, which seeds torch per worker in ``set_seed``.
            Equal explicit seeds in several workers give them the same weights.
        sub_rewards_key: where the vector of K sub-rewards is found (``[*batch, K]``).
        task_reward_key: unweighted task reward added to the scalarisation (``[*batch, 1]``);
            ``None``: there is none (0).
        reward_key: where the scalar reward is written.
        weights_key: observation key of ``w``.
        vector_reward_key: when set, the env writes its vector reward at this key (MO-Gymnasium
            through TorchRL's ``MOGymWrapper`` writes it at ``"reward"`` with shape ``[K]``); it is
            moved to ``sub_rewards_key`` (data and spec) before scalarising. See
            :meth:`for_mo_gymnasium`.
        reset_key: the partial-reset key; defaults to the parent env's only reset key.
        spiked_fraction: ``"dirichlet"`` only: the share of episodes whose w prioritises one objective
            (drawn uniformly) instead of a Dirichlet draw.
        spiked_nu: that objective's weight is ν times each other one (the eval table's w).
        spiked_top: ``[low, high]`` instead of ν: its weight is drawn from U(low, high) and the others
            share the rest equally, the lines the eval sweep walks (``plots=[sweep]``).
        alpha: the Dirichlet concentration (1: uniform on Δ_K).
    """

    MODES = ("dirichlet", "fixed", "list")
    LIST_ORDERS = ("cycle", "sample")

    def __init__(
        self,
        mode: str = "dirichlet",
        weights: Sequence[float] | Sequence[Sequence[float]] | torch.Tensor | None = None,
        *,
        num_objectives: int | None = None,
        list_order: str = "cycle",
        seed: int | None = None,
        sub_rewards_key: NestedKey = "sub_rewards",
        task_reward_key: NestedKey | None = "task_reward",
        reward_key: NestedKey = "reward",
        weights_key: NestedKey = "reward_weights",
        vector_reward_key: NestedKey | None = None,
        reset_key: NestedKey | None = None,
        spiked_fraction: float = 0.0,
        spiked_nu: float = 4.0,
        spiked_top: Sequence[float] | None = None,
        alpha: float = 1.0,
    ):
        if not (float(alpha) > 0 and float(alpha) < float("inf")):
            raise ValueError(f"alpha (the Dirichlet concentration) must be a finite number > 0, got {alpha}")
        self.alpha = float(alpha)
        if not 0.0 <= float(spiked_fraction) <= 1.0:
            raise ValueError(f"spiked_fraction must be in [0, 1], got {spiked_fraction}")
        if not float(spiked_nu) > 0:
            raise ValueError(f"spiked_nu must be > 0, got {spiked_nu}")
        self.spiked_fraction, self.spiked_nu = float(spiked_fraction), float(spiked_nu)
        self.spiked_top = None
        if spiked_top is not None:
            lo_hi = [float(x) for x in spiked_top]
            if len(lo_hi) != 2 or not 0.0 <= lo_hi[0] <= lo_hi[1] <= 1.0:
                raise ValueError(f"spiked_top must be [low, high] with 0 <= low <= high <= 1, got {list(spiked_top)}")
            self.spiked_top = tuple(lo_hi)
        if mode not in self.MODES:
            raise ValueError(f"unknown reward-weight mode {mode!r}; valid modes: {', '.join(self.MODES)}")
        if list_order not in self.LIST_ORDERS:
            raise ValueError(f"unknown list_order {list_order!r}; valid: {', '.join(self.LIST_ORDERS)}")
        self.sub_rewards_key = unravel_key(sub_rewards_key)
        self.task_reward_key = None if task_reward_key is None else unravel_key(task_reward_key)
        self.reward_key = unravel_key(reward_key)
        self.weights_key = unravel_key(weights_key)
        self.vector_reward_key = None if vector_reward_key is None else unravel_key(vector_reward_key)
        source = self.vector_reward_key if self.vector_reward_key is not None else self.sub_rewards_key
        in_keys = [source] + ([self.task_reward_key] if self.task_reward_key is not None else [])
        out_keys = [self.reward_key, self.weights_key]
        if self.vector_reward_key is not None:
            out_keys.append(self.sub_rewards_key)
        super().__init__(in_keys=in_keys, out_keys=out_keys)

        self.mode = mode
        self.list_order = list_order
        self._weight_table = self._validated_table(mode, weights, num_objectives)
        if self._weight_table is not None:
            num_objectives = self._weight_table.shape[-1]
        self._num_objectives = num_objectives
        self._reset_key = None if reset_key is None else unravel_key(reset_key)
        self._generator = torch.Generator()
        self.set_seed(seed)
        self._weights: torch.Tensor | None = None  # w of the current episode, [*batch, K]

    @classmethod
    def for_mo_gymnasium(cls, mode: str = "dirichlet", weights=None, **kwargs) -> RewardWeightTransform:
        """The transform for an MO-Gymnasium env wrapped by TorchRL (``MOGymEnv`` / ``MOGymWrapper``).

        Their vector reward arrives as ``reward`` (``[K]``) and there is no task reward: the vector is
        moved to ``sub_rewards`` and the scalar ``w·sub_rewards`` is written back to ``reward``.
        """
        kwargs.setdefault("vector_reward_key", "reward")
        kwargs.setdefault("task_reward_key", None)
        return cls(mode, weights, **kwargs)

    # ------------------------------------------------------------------ drawing w
    @staticmethod
    def _validated_table(mode, weights, num_objectives) -> torch.Tensor | None:
        if mode == "dirichlet":
            if weights is not None:
                raise ValueError("mode='dirichlet' draws its own weights; pass weights only with 'fixed' or 'list'")
            if num_objectives is not None and num_objectives < 1:
                raise ValueError(f"num_objectives must be >= 1, got {num_objectives}")
            return None
        if weights is None:
            raise ValueError(f"mode={mode!r} needs `weights`")
        table = torch.as_tensor(weights, dtype=torch.float64)
        if mode == "fixed":
            if table.ndim == 2 and table.shape[0] == 1:
                table = table[0]
            if table.ndim != 1:
                raise ValueError(f"mode='fixed' needs one weight vector of shape [K], got shape {tuple(table.shape)}")
            table = table[None]
        elif table.ndim != 2 or table.shape[0] == 0:
            raise ValueError(f"mode='list' needs weights of shape [N, K] with N >= 1, got shape {tuple(table.shape)}")
        check_reward_weights(table, num_objectives, name="weights")
        return table.to(torch.float32)

    def set_seed(self, seed: int | None) -> None:
        """Re-seed the generator of ``w`` (and restart a ``"list"`` cycle).

        ``None`` defers seeding to the first draw, which then takes its seed from torch's global RNG.
        """
        self._seeded = seed is not None
        if self._seeded:
            self._generator.manual_seed(int(seed))
        self._cursor = 0

    def draw(self, n: int) -> torch.Tensor:
        """``n`` fresh weight vectors, ``[n, K]`` float32 on the CPU, according to ``mode``."""
        k = self.num_objectives
        if not self._seeded:
            self._generator.manual_seed(int(torch.randint(0, 2**62, ()).item()))
            self._seeded = True
        if self.mode == "dirichlet":
            if self.alpha == 1.0:
                # Dirichlet(1, ..., 1): i.i.d. Exp(1) draws normalised by their sum are uniform on Δ_K.
                gaps = torch.empty(n, k, dtype=torch.float64).exponential_(generator=self._generator)
            else:
                # Dirichlet(α): normalised Gamma(α) draws. torch's Gamma sampler takes no generator, so it
                # runs on the global RNG re-seeded from ours inside fork_rng: reproducible, and the
                # caller's global stream is left as it was.
                seed = int(torch.randint(0, 2**62, (), generator=self._generator).item())
                with torch.random.fork_rng(devices=[]):
                    torch.manual_seed(seed)
                    gaps = torch._standard_gamma(torch.full((n, k), self.alpha, dtype=torch.float64))
                gaps = gaps.clamp(min=1e-300)
            w = (gaps / gaps.sum(-1, keepdim=True)).to(torch.float32)
            if (
                self.spiked_fraction > 0
            ):  # a share of episodes under one objective prioritised nu x (the eval table's w)
                spiked = torch.rand(n, generator=self._generator) < self.spiked_fraction
                which = torch.randint(k, (n,), generator=self._generator)
                if self.spiked_top is None:
                    raw = torch.ones(n, k).scatter_(1, which[:, None], self.spiked_nu)
                    line = raw / raw.sum(-1, keepdim=True)
                else:  # the eval sweep's lines: w_k ~ U(low, high), the others equal
                    lo, hi = self.spiked_top
                    top = lo + (hi - lo) * torch.rand(n, generator=self._generator)
                    line = ((1 - top) / (k - 1))[:, None].expand(n, k).clone().scatter_(1, which[:, None], top[:, None])
                w = torch.where(spiked[:, None], line, w)
            return w
        table = self._weight_table
        if self.mode == "fixed":
            return table.expand(n, k).clone()
        if self.list_order == "cycle":
            idx = (self._cursor + torch.arange(n)) % table.shape[0]
            self._cursor = (self._cursor + n) % table.shape[0]
        else:
            idx = torch.randint(table.shape[0], (n,), generator=self._generator)
        return table[idx]

    # ------------------------------------------------------------------ keys and sizes
    @property
    def num_objectives(self) -> int:
        """K: given, implied by ``weights``, or read from the parent env's sub-reward spec."""
        if self._num_objectives is None:
            spec = self._source_spec()
            if spec is None:
                raise RuntimeError(
                    "RewardWeightTransform cannot tell K: pass num_objectives or weights, or attach it to an env"
                )
            self._num_objectives = int(spec.shape[-1])
        return self._num_objectives

    def _source_spec(self):
        parent = self.parent
        if parent is None:
            return None
        key = self.vector_reward_key if self.vector_reward_key is not None else self.sub_rewards_key
        for spec in (parent.full_reward_spec, parent.full_observation_spec):
            if key in spec.keys(True, True):
                return spec[key]
        raise KeyError(
            f"RewardWeightTransform: the sub-reward entry {key!r} is in neither the reward nor the observation "
            f"spec of the env (reward keys: {list(parent.full_reward_spec.keys(True, True))}, observation keys: "
            f"{list(parent.full_observation_spec.keys(True, True))}); set sub_rewards_key / vector_reward_key"
        )

    def _check_k_against_env(self) -> None:
        spec = self._source_spec()
        if spec is not None and spec.shape[-1] != self.num_objectives:
            raise ValueError(
                f"reward weights have K={self.num_objectives} objectives but the env's sub-rewards have "
                f"K={spec.shape[-1]} (spec shape {tuple(spec.shape)})"
            )

    @property
    def reset_key(self) -> NestedKey:
        if self._reset_key is None:
            reset_keys = self.parent.reset_keys
            if len(reset_keys) != 1:
                raise RuntimeError(
                    f"the env has reset keys {reset_keys}; pass reset_key= to RewardWeightTransform to choose one"
                )
            self._reset_key = reset_keys[0]
        return self._reset_key

    # ------------------------------------------------------------------ specs
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        self._check_k_against_env()
        batch = observation_spec.shape
        observation_spec[self.weights_key] = Bounded(
            low=0.0,
            high=1.0,
            shape=(*batch, self.num_objectives),
            dtype=torch.float32,
            device=observation_spec.device,
        )
        return observation_spec

    def transform_reward_spec(self, reward_spec: Composite) -> Composite:
        batch = reward_spec.shape
        if self.vector_reward_key is not None and self.vector_reward_key in reward_spec.keys(True, True):
            vector_spec = reward_spec[self.vector_reward_key].clone()
            if self.vector_reward_key != self.reward_key:
                del reward_spec[self.vector_reward_key]
            reward_spec[self.sub_rewards_key] = vector_spec
        reward_spec[self.reward_key] = Unbounded(shape=(*batch, 1), dtype=torch.float32, device=reward_spec.device)
        return reward_spec

    # ------------------------------------------------------------------ reset and step
    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        batch = tensordict_reset.batch_size
        k = self.num_objectives
        device = tensordict_reset.device
        previous = self._weights
        reset = _get_reset(self.reset_key, tensordict)
        if previous is None or previous.shape[:-1] != batch or reset.shape != batch or bool(reset.all()):
            weights = self.draw(batch.numel()).reshape(*batch, k)
        else:
            reset = reset.to(previous.device)
            weights = previous.clone()
            weights[reset] = self.draw(int(reset.sum())).to(previous.device)
        if device is not None:
            weights = weights.to(device)
        self._weights = weights
        tensordict_reset.set(self.weights_key, weights)
        return tensordict_reset

    def _reset_on_native_autoreset(self, tensordict, tensordict_reset):
        return self._reset(tensordict, tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        weights = tensordict.get(self.weights_key, None)
        if weights is None:
            if self._weights is None:
                raise RuntimeError("RewardWeightTransform: step called before reset (no reward weights drawn yet)")
            weights = self._weights
        next_tensordict.set(self.weights_key, weights)
        return self._call(next_tensordict)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self.vector_reward_key is not None:
            vector = next_tensordict.get(self.vector_reward_key, None)
            if vector is None:
                raise KeyError(
                    f"RewardWeightTransform: vector reward {self.vector_reward_key!r} not found in {list(next_tensordict.keys(True, True))}"
                )
            if self.vector_reward_key != self.reward_key:
                del next_tensordict[self.vector_reward_key]
            next_tensordict.set(self.sub_rewards_key, vector)
        sub_rewards = next_tensordict.get(self.sub_rewards_key, None)
        if sub_rewards is None:
            raise KeyError(
                f"RewardWeightTransform: sub-rewards {self.sub_rewards_key!r} not found in {list(next_tensordict.keys(True, True))}"
            )
        weights = next_tensordict.get(self.weights_key)
        if sub_rewards.shape[-1] != weights.shape[-1]:
            raise ValueError(
                f"sub-rewards have K={sub_rewards.shape[-1]} but reward weights have K={weights.shape[-1]}"
            )
        reward = (weights * sub_rewards.to(weights.dtype)).sum(-1, keepdim=True)
        if self.task_reward_key is not None:
            task_reward = next_tensordict.get(self.task_reward_key, None)
            if task_reward is None:
                raise KeyError(
                    f"RewardWeightTransform: task reward {self.task_reward_key!r} not found; pass task_reward_key=None if the env has none"
                )
            reward = reward + task_reward.to(reward.dtype).reshape(reward.shape)
        next_tensordict.set(self.reward_key, reward)
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise NotImplementedError(
            "RewardWeightTransform draws per-episode state; use it inside a TransformedEnv, not on stored data"
        )

    def __repr__(self) -> str:
        k = self._num_objectives if self._num_objectives is not None else "?"
        return (
            f"{type(self).__name__}(mode={self.mode!r}, K={k}, sub_rewards={self.sub_rewards_key!r}, "
            f"task_reward={self.task_reward_key!r}, reward={self.reward_key!r}, weights={self.weights_key!r})"
        )
