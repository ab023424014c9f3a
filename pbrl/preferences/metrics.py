"""Metrics of weight prediction (paper Sec. 4.1, Tables 3–4).

* :func:`cosine_similarity` – "Sim" of Table 3: cosine between predicted and expert weights.
* :func:`gini_index` (alias :func:`ggi`) – "GGI" of Table 3: how peaked a weight vector is.
* :func:`win_rate` – Table 4's human-evaluation score over scenario–trajectory matches.

GGI normalisation
-----------------
The paper cites Weymark's generalised Gini index and reports 0.800 for every pairwise-comparison
prediction (Table 3), i.e. for a one-hot 5-vector. With w sorted ascending, w_(1) ≤ … ≤ w_(K),
mean μ = (1/K)Σw, Weymark's index with the Gini weights ω_i = (2(K − i) + 1)/K² is

    GGI(w) = 1 − (1/μ) Σ_i ω_i w_(i)  =  Σ_i Σ_j |w_i − w_j| / (2 K² μ),

the classic Gini coefficient (mean absolute difference over twice the mean). For w = e_k: the
only non-zero sorted entry is w_(K) = 1 with ω_K = 1/K², μ = 1/K, so GGI = 1 − 1/K = (K − 1)/K,
which is 0.8 for K = 5 (and 2/3 for K = 3). For the uniform vector all |w_i − w_j| vanish:
GGI = 0. No further rescaling is applied, because (K − 1)/K is exactly the paper's 0.800.
"""

from __future__ import annotations

import numpy as np


def cosine_similarity(predicted, expert) -> np.ndarray | float:
    """Cosine similarity between predicted and expert weight vectors (row-wise on batches)."""
    p = np.asarray(predicted, dtype=np.float64)
    e = np.asarray(expert, dtype=np.float64)
    if p.shape[-1] != e.shape[-1]:
        raise ValueError(f"predicted weights have K={p.shape[-1]} but expert weights have K={e.shape[-1]}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(e))):
        raise ValueError("cosine similarity of non-finite weights (NaN or inf) is undefined")
    num = np.sum(p * e, axis=-1)
    den = np.linalg.norm(p, axis=-1) * np.linalg.norm(e, axis=-1)
    if np.any(den == 0):
        raise ValueError("cosine similarity is undefined for an all-zero weight vector")
    out = num / den
    return float(out) if np.ndim(out) == 0 else out


def gini_index(weights) -> np.ndarray | float:
    """The paper's GGI: Gini coefficient Σ_iΣ_j|w_i − w_j| / (2K²μ) (see module docstring).

    0 for the uniform vector, (K − 1)/K (0.8 for K = 5) for a one-hot vector. Row-wise on batches.
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.shape[-1] < 1:
        raise ValueError("Gini index of an empty vector is undefined")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("Gini index needs finite, non-negative weights")
    k = w.shape[-1]
    mu = w.mean(axis=-1)
    if np.any(mu == 0):
        raise ValueError("Gini index is undefined for an all-zero weight vector")
    ws = np.sort(w, axis=-1)
    i = np.arange(1, k + 1)
    omega = (2 * (k - i) + 1) / k**2
    out = 1.0 - (ws @ omega) / mu
    out = np.maximum(out, 0.0)  # clip −1e-17 rounding on uniform vectors
    return float(out) if np.ndim(out) == 0 else out


#: The paper's name for :func:`gini_index`.
ggi = gini_index


def win_rate(judgements) -> float:
    """Human-evaluation win rate 1/(S(S−1)) Σ_i Σ_{j≠i} H(ζ_i, τ_i, τ_j) (paper Sec. 4.1).

    ``judgements`` is an S×S array: entry (i, j) is H(ζ_i, τ_i, τ_j), 1 when, shown scenario ζ_i,
    the judge prefers τ_i (generated with the weights predicted for ζ_i) over τ_j (generated for
    ζ_j), else 0. Values in [0, 1] are allowed (e.g. the fraction of participants preferring τ_i).
    The diagonal is ignored. (The paper writes K for the number of scenarios; S here, to keep K
    for objectives.)
    """
    h = np.asarray(judgements, dtype=np.float64)
    if h.ndim != 2 or h.shape[0] != h.shape[1]:
        raise ValueError(f"judgements must be a square S×S matrix, got shape {h.shape}")
    s = h.shape[0]
    if s < 2:
        raise ValueError("the win rate needs at least two scenarios")
    off = ~np.eye(s, dtype=bool)
    vals = h[off]
    if not np.all(np.isfinite(vals)) or np.any(vals < 0) or np.any(vals > 1):
        raise ValueError("judgements off the diagonal must be finite and lie in [0, 1]")
    return float(vals.sum() / (s * (s - 1)))


def scenario_judgements(scenario_weights, trajectory_returns) -> np.ndarray:
    """H(ζ_i, τ_i, τ_j) from a judge who scores τ by the scenario's expert weights: w_iᵀ r(τ).

    ``scenario_weights`` (S, K) are the expert weights of the scenarios, ``trajectory_returns``
    (S, K) the summed sub-rewards r(τ_i) of the trajectory generated for each scenario. Entry
    (i, j) is 1 when w_iᵀr(τ_i) > w_iᵀr(τ_j), ½ on a tie, 0 otherwise; pass to :func:`win_rate`.
    This is a simulated judge for tests and benchmarks, not a replacement for human raters.
    """
    w = np.asarray(scenario_weights, dtype=np.float64)
    r = np.asarray(trajectory_returns, dtype=np.float64)
    if w.shape != r.shape or w.ndim != 2:
        raise ValueError(f"scenario weights {w.shape} and trajectory returns {r.shape} must both be (S, K)")
    score = w @ r.T  # score[i, j] = w_iᵀ r(τ_j)
    own = np.diag(score)[:, None]
    return np.where(own > score, 1.0, np.where(own == score, 0.5, 0.0))
