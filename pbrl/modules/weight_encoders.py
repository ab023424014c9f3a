"""Reward-weight encoders: how the policy reads ``w ∈ Δ_K`` (paper Sec. 3.2; Supp. "Is Codebook Effective").

* ``codebook`` (the paper's): an FFNN lifts w to 30 scores (Linear(K→20), ReLU, Linear(20→30)), a
  softmax turns them into mixing coefficients, and the embedding is the convex combination of 30
  learnable codes of size K·12 (initialised N(0, 1)).
* ``lookup`` (ablation, after Ask4Help): each objective's weight rounded to tenths is an integer
  level 0–10, embedded by one table per objective; the K embeddings are concatenated.
* ``raw`` (ablation): w itself.

``standardize: true`` (codebook, raw) feeds ``(w − 1/K) / σ_K`` instead of ``w``, with σ_K the
per-component std of Dirichlet(1) on Δ_K: each input then varies by about 1 across training prompts.
Fed raw, a component of w varies by σ_5 ≈ 0.16, the codebook's 30 scores barely move, and its
softmax stays at uniform mixing, so the embedding hardly depends on w (measured on a 1.2M-frame
`cpu_quick` policy: mixing entropy 3.38 of ln 30 = 3.40 nats for every prioritised w).

Every encoder checks its input is on Δ_K (:func:`~pbrl.modules.simplex.check_reward_weights`) and
is differentiable in w, which demonstration-based weight inference needs (Sec. 3.3).
"""

from __future__ import annotations

import inspect

import torch
from torch import nn

from pbrl.modules.simplex import check_reward_weights

__all__ = [
    "CodebookWeightEncoder",
    "LookupWeightEncoder",
    "NoWeightEncoder",
    "RawWeightEncoder",
    "WEIGHT_ENCODERS",
    "make_weight_encoder",
    "standardized_weights",
]


def standardized_weights(weights: torch.Tensor, num_objectives: int) -> torch.Tensor:
    """``(w − 1/K) / σ_K``, σ_K the per-component std of Dirichlet(1) on Δ_K (see the module docstring)."""
    k = int(num_objectives)
    std = ((k - 1) / (k * k * (k + 1))) ** 0.5 if k > 1 else 1.0
    return (weights - 1.0 / k) / std


class _WeightEncoder(nn.Module):
    """Common input check: ``w [..., K]`` must lie on Δ_K (set ``validate=False`` to skip, e.g. under vmap)."""

    def __init__(self, num_objectives: int, validate: bool = True):
        super().__init__()
        if int(num_objectives) < 1:
            raise ValueError(f"num_objectives must be >= 1, got {num_objectives}")
        self.num_objectives = int(num_objectives)
        self.validate = bool(validate)
        self.standardize = False  # codebook and raw take it as an option

    def _checked(self, weights: torch.Tensor) -> torch.Tensor:
        if self.validate:
            check_reward_weights(weights, self.num_objectives)
        return weights

    def _input(self, weights: torch.Tensor) -> torch.Tensor:
        """The checked weights, standardised when ``self.standardize`` (see the module docstring)."""
        weights = self._checked(weights)
        return standardized_weights(weights, self.num_objectives) if self.standardize else weights


class CodebookWeightEncoder(_WeightEncoder):
    """``w [..., K]`` → ``[..., K·code_dim_per_objective]``: a softmax-weighted mixture of learnable codes."""

    def __init__(
        self,
        num_objectives: int,
        hidden: int = 20,
        num_codes: int = 30,
        code_dim_per_objective: int = 12,
        standardize: bool = False,
        validate: bool = True,
    ):
        super().__init__(num_objectives, validate)
        self.standardize = bool(standardize)
        self.scorer = nn.Sequential(nn.Linear(self.num_objectives, hidden), nn.ReLU(), nn.Linear(hidden, num_codes))
        self.codebook = nn.Parameter(torch.randn(num_codes, self.num_objectives * code_dim_per_objective))
        self.out_features = self.num_objectives * code_dim_per_objective

    def code_probabilities(self, weights: torch.Tensor) -> torch.Tensor:
        """Mixing coefficients over the codes, ``[..., num_codes]`` (non-negative, summing to 1)."""
        return self.scorer(self._input(weights)).softmax(dim=-1)

    def forward(self, weights: torch.Tensor) -> torch.Tensor:
        return self.code_probabilities(weights) @ self.codebook


class LookupWeightEncoder(_WeightEncoder):
    """``w [..., K]`` → ``[..., K·embedding_dim]``: per-objective tables over integer levels round(levels·w).

    The forward value is exactly the table lookup of the rounded levels (the paper's ablation). The
    gradient with respect to w is that of the piecewise-linear interpolation between neighbouring
    levels (a straight-through estimate), so w can still be inferred by gradient descent.
    """

    def __init__(self, num_objectives: int, levels: int = 10, embedding_dim: int = 12, validate: bool = True):
        super().__init__(num_objectives, validate)
        if int(levels) < 1:
            raise ValueError(f"levels must be >= 1, got {levels}")
        self.levels = int(levels)
        self.tables = nn.ModuleList(nn.Embedding(self.levels + 1, embedding_dim) for _ in range(self.num_objectives))
        self.out_features = self.num_objectives * embedding_dim

    def integer_weights(self, weights: torch.Tensor) -> torch.Tensor:
        """The integer weight levels, ``round(levels · w)`` (halves up) in 0..levels, ``[..., K]`` int64."""
        return torch.floor(self._checked(weights) * self.levels + 0.5).long().clamp_(0, self.levels)

    def forward(self, weights: torch.Tensor) -> torch.Tensor:
        levels = self.integer_weights(weights)
        scaled = weights * self.levels
        low = scaled.detach().floor().long().clamp_(0, self.levels - 1)
        frac = (scaled - low).unsqueeze(-1)
        parts = []
        for k, table in enumerate(self.tables):
            exact = table(levels[..., k])
            # Tables detached here: this term carries the w-gradient only; the tables learn through `exact`.
            below, above = table(low[..., k]).detach(), table(low[..., k] + 1).detach()
            interp = below + (above - below) * frac[..., k, :]
            parts.append(exact + (interp - interp.detach()))
        return torch.cat(parts, dim=-1)


class RawWeightEncoder(_WeightEncoder):
    """``w [..., K]`` → ``w`` (or its standardised form): no learnt encoding (ablation)."""

    def __init__(self, num_objectives: int, standardize: bool = False, validate: bool = True):
        super().__init__(num_objectives, validate)
        self.standardize = bool(standardize)
        self.out_features = self.num_objectives

    def forward(self, weights: torch.Tensor) -> torch.Tensor:
        return self._input(weights)


class NoWeightEncoder(_WeightEncoder):
    """``w [..., K]`` → an empty embedding ``[..., 0]``: the policy ignores ``w`` (the single-objective
    EmbCLIP and Prioritized EmbCLIP baselines, which are trained on one fixed reward)."""

    def __init__(self, num_objectives: int, validate: bool = True):
        super().__init__(num_objectives, validate)
        self.out_features = 0

    def forward(self, weights: torch.Tensor) -> torch.Tensor:
        return self._checked(weights)[..., :0]


#: Weight encoders by the name a model config uses.
WEIGHT_ENCODERS: dict[str, type[_WeightEncoder]] = {
    "codebook": CodebookWeightEncoder,
    "lookup": LookupWeightEncoder,
    "raw": RawWeightEncoder,
    "none": NoWeightEncoder,
}


def make_weight_encoder(name: str, num_objectives: int, **kwargs) -> _WeightEncoder:
    """Build the weight encoder registered as ``name``; unknown names or options raise ``ValueError``."""
    if name not in WEIGHT_ENCODERS:
        raise ValueError(f"unknown weight encoder {name!r}; valid names: {', '.join(sorted(WEIGHT_ENCODERS))}")
    cls = WEIGHT_ENCODERS[name]
    allowed = set(inspect.signature(cls.__init__).parameters) - {"self", "num_objectives"}
    unknown = set(kwargs) - allowed
    if unknown:
        raise ValueError(
            f"weight encoder {name!r} has no option(s) {sorted(unknown)}; valid options: {sorted(allowed)}"
        )
    return cls(num_objectives, **kwargs)
