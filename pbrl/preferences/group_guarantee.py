"""Theorem 1 of Supplementary A: when is a group label trustworthy enough to cut Δ_K?

With paired rollouts whose sub-reward differences are r₂ − r₁ = c(a − (b₁ + b₂)/2 · 1), groups
G1 = {aᵀw > b₁}, G2 = {aᵀw < b₂} and the group-preference rule "a group is preferred when it
wins ≥ αM of the M pairs", Theorem 1 states

    P(G2 ≻ G1 | w* ∈ G1) ≤ δ   if   M ≥ (−log δ − 1/2) / (α(1 + c(b₁ − b₂)/2) − 1 − (1 − α) log(1 − α)).

The paper fixes b₁ − b₂ = 0.5 and c = 1.4/(b₁ − b₂), so c(b₁ − b₂)/2 = 0.7 (the theorem's
"0.25c" with c = 2.8). Worked example (Supp. A): α = 2/3, δ = 0.05 gives M > 4.996.

Only the pair (α, δ) and the group size M enter Algorithm 1's decision to add a half-space
constraint: :func:`guarantee_holds`.
"""

from __future__ import annotations

import math

#: The paper's constants: b₁ − b₂ = 0.5 and c = 1.4 / (b₁ − b₂) = 2.8.
PAPER_GAP = 0.5
PAPER_C = 1.4 / PAPER_GAP
#: c(b₁ − b₂)/2 = 0.7: the Bradley–Terry logit by which every pair favours the group on w*'s side
#: when w* lies outside the band between the groups (the "0.25c" of Theorem 1).
PAPER_MARGIN = PAPER_C * PAPER_GAP / 2


def _check(alpha: float, delta: float) -> None:
    if not 0.5 < alpha <= 1.0:
        raise ValueError(f"the group-preference threshold α must lie in (1/2, 1], got {alpha}")
    if not 0.0 < delta < 1.0:
        raise ValueError(f"the error level δ must lie in (0, 1), got {delta}")


def group_size_bound(alpha: float, delta: float, *, c: float = PAPER_C, gap: float = PAPER_GAP) -> float:
    """Theorem 1's lower bound on the group size M for error ≤ δ at threshold α.

    ``gap`` is b₁ − b₂ and ``c`` the reward-difference scale of the paired construction.
    Returns ``inf`` when the denominator is not positive (no M gives the guarantee) and 0 when
    the numerator is not positive (δ ≥ e^{−1/2}: every M does).
    """
    _check(alpha, delta)
    if c <= 0 or gap <= 0:
        raise ValueError("c and the gap b₁ − b₂ must be positive")
    tail = 0.0 if alpha == 1.0 else (1.0 - alpha) * math.log(1.0 - alpha)
    denominator = alpha * (1.0 + 0.5 * gap * c) - 1.0 - tail
    numerator = -math.log(delta) - 0.5
    if numerator <= 0:
        return 0.0
    if denominator <= 0:
        return math.inf
    return numerator / denominator


def guarantee_holds(group_size: int, alpha: float, delta: float, *, c: float = PAPER_C, gap: float = PAPER_GAP) -> bool:
    """True when M = ``group_size`` satisfies Theorem 1's bound for (α, δ)."""
    if int(group_size) != group_size or group_size < 1:
        raise ValueError(f"the group size M must be a positive integer, got {group_size}")
    return group_size >= group_size_bound(alpha, delta, c=c, gap=gap)
