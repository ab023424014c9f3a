"""The reward-weight simplex Δ_K = {w ∈ R_+^K : ||w||_1 = 1} (paper Sec. 3.2).

Every reward-weight vector that enters the system — drawn by the environment transform, fixed by a
user, or fed to a weight encoder — must lie on Δ_K. :func:`check_reward_weights` is the one place
that says what "valid" means, so the transform and the policy reject the same inputs with the same
messages.
"""

from __future__ import annotations

import torch

#: Default tolerance on |sum(w) - 1|; float32 normalisation of K <= 16 terms is accurate to ~1e-6.
SIMPLEX_ATOL = 1e-4


def _is_vmapped(tensor: torch.Tensor) -> bool:
    """Whether ``tensor`` is a functorch batched tensor (inside ``torch.vmap``)."""
    is_batched = getattr(torch._C._functorch, "is_batchedtensor", None)
    return bool(is_batched(tensor)) if is_batched is not None else False


def check_reward_weights(
    weights: torch.Tensor,
    num_objectives: int | None = None,
    *,
    atol: float = SIMPLEX_ATOL,
    name: str = "reward_weights",
) -> torch.Tensor:
    """Raise ``ValueError`` naming the problem unless every row of ``weights`` lies on Δ_K.

    ``weights`` has shape ``[..., K]``. Checks, in order: floating dtype, K matches
    ``num_objectives`` (when given), finite (no NaN/inf), non-negative, sums to 1 within ``atol``.
    Returns ``weights`` unchanged so the call can be used inline. Inside ``torch.vmap`` only the
    dtype and shape checks run.
    """
    if not isinstance(weights, torch.Tensor):
        weights = torch.as_tensor(weights)
    if not weights.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got dtype {weights.dtype}")
    if weights.ndim == 0:
        raise ValueError(f"{name} must have shape [..., K], got a scalar")
    k = weights.shape[-1]
    if num_objectives is not None and k != num_objectives:
        raise ValueError(
            f"{name} has the wrong number of objectives: expected K={num_objectives}, "
            f"got K={k} (shape {tuple(weights.shape)})"
        )
    if k == 0:
        raise ValueError(f"{name} must have at least one objective (K >= 1)")
    if weights.numel() == 0 or _is_vmapped(weights):
        # Under vmap (e.g. TorchRL's GAE evaluating the critic on t and t+1) value-dependent
        # checks are impossible; shapes were checked above and the data came from the env.
        return weights
    finite = torch.isfinite(weights)
    if not bool(finite.all()):
        bad = weights[~finite][0].item()
        raise ValueError(f"{name} must be finite, found {bad} (NaN or inf)")
    if bool((weights < 0).any()):
        raise ValueError(
            f"{name} must be non-negative (on the simplex Δ_K), found minimum {weights.min().item():.6g}"
        )
    sums = weights.sum(-1)
    err = (sums - 1).abs()
    if bool((err > atol).any()):
        worst = sums.reshape(-1)[err.reshape(-1).argmax()].item()
        raise ValueError(
            f"{name} must sum to 1 (on the simplex Δ_K), found a sum of {worst:.6g} "
            f"(tolerance {atol:g})"
        )
    return weights
