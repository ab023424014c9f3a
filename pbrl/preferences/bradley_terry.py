"""Preference likelihoods under the Bradley–Terry model (paper Sec. 3.3, Supplementary A).

Pairwise: P(τ1 ≻ τ2; w) = σ(β wᵀ(r(τ1) − r(τ2))), β the assumed rationality (the paper: β = 1).

Group (M paired rollouts τ¹_j, τ²_j, j = 1..M): the count X = #{j : τ¹_j ≻ τ²_j} of the M
Bradley–Terry comparisons is Poisson-binomial with p_j = σ(β wᵀ(r(τ¹_j) − r(τ²_j))). Under the
group-preference rule of Supplementary A, G1 is declared preferred when X ≥ αM and G2 when
M − X ≥ αM (α > 1/2, so at most one holds; otherwise the user skips). Two group likelihoods:

* ``"alpha_rule"`` (default): P(y | w, a label was given) = P(rule gives y) / P(rule gives a label),
  exact for a user following the rule, conditioned on the query not being skipped;
* ``"pairs"``: the label is taken to hold for each of the M pairs, Σ_j log σ(±β wᵀΔr_j).

All functions take a batch of weights W of shape (S, K) and return (S,) log-likelihoods; they are
written in torch (float64) so that the MLE gets exact gradients and the posterior sampler gets
fast batched evaluation from the same code.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from pbrl.preferences.comparisons import PREFER_FIRST, SKIP, GroupComparisons, PairwiseComparisons

GROUP_LIKELIHOODS = ("alpha_rule", "pairs")


def required_count(group_size: int, alpha: float) -> int:
    """Smallest count m with m ≥ αM: the number of pair wins that makes a group preferred."""
    if not 0.5 < alpha <= 1.0:
        raise ValueError(f"the group-preference threshold α must lie in (1/2, 1], got {alpha}")
    return int(math.ceil(alpha * group_size - 1e-9))


def _as_tensor(w) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(w) if not isinstance(w, torch.Tensor) else w, dtype=torch.float64)
    return t.unsqueeze(0) if t.ndim == 1 else t


def signed_pairwise_differences(data: PairwiseComparisons) -> np.ndarray:
    """(N_labelled, K) rows s_i (r(τ_i1) − r(τ_i2)), s_i = +1 if τ_i1 preferred, −1 otherwise."""
    keep = data.labels != SKIP
    diff = data.sub_rewards_first[keep] - data.sub_rewards_second[keep]
    sign = np.where(data.labels[keep] == PREFER_FIRST, 1.0, -1.0)
    return diff * sign[:, None]


def pairwise_log_likelihood(weights, signed_diffs, rationality: float = 1.0) -> torch.Tensor:
    """Σ_i log σ(β wᵀ d_i) for each row of ``weights`` (S, K); d_i from :func:`signed_pairwise_differences`."""
    w = _as_tensor(weights)
    d = torch.as_tensor(signed_diffs, dtype=torch.float64)
    return F.logsigmoid(rationality * (w @ d.T)).sum(dim=-1)


_LOG_ZERO = -1e4


def _poisson_binomial_log_pmf(log_p: torch.Tensor, log_q: torch.Tensor) -> torch.Tensor:
    """log P(X = m), m = 0..M, for X = Σ_j Bernoulli(p_j); inputs (..., M) → output (..., M+1)."""
    m = log_p.shape[-1]
    shape = log_p.shape[:-1]
    # impossible counts get a large finite log-probability instead of −inf, so that
    # logaddexp never sees (−inf, −inf), whose gradient is NaN
    out = torch.full((*shape, m + 1), _LOG_ZERO, dtype=log_p.dtype)
    out[..., 0] = 0.0
    for j in range(m):
        stay = out + log_q[..., j : j + 1]
        move = torch.cat(
            [torch.full((*shape, 1), _LOG_ZERO, dtype=log_p.dtype), out[..., :-1] + log_p[..., j : j + 1]], dim=-1
        )
        out = torch.logaddexp(stay, move).clamp(min=_LOG_ZERO)
    return out


def group_label_log_probs(
    weights, sub_rewards_first, sub_rewards_second, alpha: float, rationality: float = 1.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """log P(G1 declared preferred), log P(G2 declared preferred) under the α-rule.

    ``sub_rewards_*`` are (N, M, K); returns two (S, N) tensors for weights (S, K).
    """
    w = _as_tensor(weights)
    diff = torch.as_tensor(np.asarray(sub_rewards_first) - np.asarray(sub_rewards_second), dtype=torch.float64)
    z = rationality * torch.einsum("sk,nmk->snm", w, diff)
    log_pmf = _poisson_binomial_log_pmf(F.logsigmoid(z), F.logsigmoid(-z))
    m = diff.shape[1]
    need = required_count(m, alpha)
    log_first = torch.logsumexp(log_pmf[..., need:], dim=-1)
    log_second = torch.logsumexp(log_pmf[..., : m - need + 1], dim=-1)
    return log_first, log_second


def group_log_likelihood(
    weights,
    data: GroupComparisons,
    *,
    alpha: float = 2 / 3,
    rationality: float = 1.0,
    likelihood: str = "alpha_rule",
    informative_skips: bool = False,
) -> torch.Tensor:
    """Σ_n log P(y_n | G¹_n, G²_n; w) over the labelled group comparisons, for weights (S, K).

    With ``informative_skips`` (α-rule only) skipped queries count too, through
    P(skip | w) = 1 − P(G1) − P(G2), and labelled ones through their unconditional probability:
    the full likelihood of a user who follows the α-rule (a skip says the groups look alike).
    """
    if likelihood not in GROUP_LIKELIHOODS:
        raise ValueError(f"unknown group likelihood {likelihood!r}; choose one of {GROUP_LIKELIHOODS}")
    if informative_skips:
        if likelihood != "alpha_rule":
            raise ValueError("informative skips need the 'alpha_rule' group likelihood")
        w = _as_tensor(weights)
        log_first, log_second = group_label_log_probs(
            w, data.sub_rewards_first, data.sub_rewards_second, alpha, rationality
        )
        log_skip = torch.log1p(-torch.exp(torch.logaddexp(log_first, log_second)).clamp(max=1 - 1e-12))
        y = torch.as_tensor(data.labels)
        chosen = torch.where(y == PREFER_FIRST, log_first, torch.where(y == SKIP, log_skip, log_second))
        return chosen.sum(dim=-1)
    keep = data.labels != SKIP
    r1 = data.sub_rewards_first[keep]
    r2 = data.sub_rewards_second[keep]
    first = torch.as_tensor(data.labels[keep] == PREFER_FIRST)
    w = _as_tensor(weights)
    if r1.shape[0] == 0:
        return torch.zeros(w.shape[0], dtype=torch.float64)
    if likelihood == "pairs":
        sign = torch.where(first, 1.0, -1.0).to(torch.float64)
        diff = torch.as_tensor(r1 - r2, dtype=torch.float64) * sign[:, None, None]
        return F.logsigmoid(rationality * torch.einsum("sk,nmk->snm", w, diff)).sum(dim=(-1, -2))
    log_first, log_second = group_label_log_probs(w, r1, r2, alpha, rationality)
    log_label = torch.logaddexp(log_first, log_second)
    chosen = torch.where(first, log_first, log_second)
    return (chosen - log_label).sum(dim=-1)
