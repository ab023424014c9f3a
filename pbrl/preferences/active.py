"""Active query selection from posterior samples (beyond the paper).

Instead of random queries, choose the next one to be as informative about w as possible, using
samples w_s ~ p(w | data) (from :mod:`pbrl.preferences.posterior`):

* pairwise – among candidate trajectories already rolled out, pick the pair (i, j) maximising the
  mutual information between its label y and w (BALD):
  I(y; w) = H(E_s[p_s]) − E_s[H(p_s)], p_s = σ(β w_sᵀ(r_i − r_j));
  a pair is informative when the posterior is unsure about its label *and* each posterior sample
  is confident about it.
* group – the same criterion over the three outcomes of the α-rule (group 1, group 2, skip):
  among candidate group queries already rolled out, pick the one maximising I(y; w)
  (:func:`select_group_query`). Candidate splits can be proposed from the posterior by
  :func:`select_group_split`: the direction (random ones and the posterior's principal axes)
  and threshold (posterior median) whose split, if the rejected group's weights were removed,
  leaves the least expected posterior variance.
"""

from __future__ import annotations

import numpy as np

from pbrl.preferences.bradley_terry import group_label_log_probs


def _binary_entropy(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return -(p * np.log(p) + (1 - p) * np.log1p(-p))


def pairwise_information(
    posterior_samples, sub_rewards_first, sub_rewards_second, rationality: float = 1.0
) -> np.ndarray:
    """BALD score I(y; w) of each candidate pair (rows of the two (P, K) arrays)."""
    w = np.asarray(posterior_samples, dtype=np.float64)
    d = np.asarray(sub_rewards_first, dtype=np.float64) - np.asarray(sub_rewards_second, dtype=np.float64)
    z = rationality * (w @ d.T)  # (S, P)
    p = 0.5 * (1.0 + np.tanh(0.5 * z))
    return _binary_entropy(p.mean(axis=0)) - _binary_entropy(p).mean(axis=0)


def _thin(samples: np.ndarray, max_samples: int, rng) -> np.ndarray:
    """At most ``max_samples`` posterior samples, drawn without replacement."""
    if samples.shape[0] <= max_samples:
        return samples
    return samples[np.random.default_rng(rng).choice(samples.shape[0], max_samples, replace=False)]


def select_pairwise_query(
    posterior_samples,
    candidate_sub_rewards,
    rationality: float = 1.0,
    max_samples: int = 1000,
    rng: np.random.Generator | int | None = None,
) -> tuple[int, int, float]:
    """Indices (i, j) of the most informative pair among P candidate rollouts (P, K), and its score."""
    c = np.asarray(candidate_sub_rewards, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 2:
        raise ValueError("active selection needs a (P, K) array of at least two candidate rollouts")
    w = np.asarray(posterior_samples, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] != c.shape[1]:
        raise ValueError(f"posterior samples {w.shape} and candidates {c.shape} disagree on K")
    w = _thin(w, max_samples, rng)
    i, j = np.triu_indices(c.shape[0], k=1)
    score = pairwise_information(w, c[i], c[j], rationality)
    best = int(np.argmax(score))
    return int(i[best]), int(j[best]), float(score[best])


def _trace_cov(x: np.ndarray) -> float:
    if x.shape[0] < 2:
        return 0.0
    return float(np.sum(x.var(axis=0)))


def select_group_split(
    posterior_samples, gap: float, num_random_directions: int = 24, rng: np.random.Generator | int | None = None
) -> tuple[np.ndarray, float, float]:
    """(unit direction u ⟂ 1, threshold t, score) of the best split uᵀw = t (see module docstring).

    The groups are then {uᵀw ≥ t + gap/2} and {uᵀw ≤ t − gap/2}; ``score`` is the expected trace
    of the remaining posterior covariance.
    """
    rng = np.random.default_rng(rng)
    w = np.asarray(posterior_samples, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] < 10:
        raise ValueError("active group selection needs at least 10 posterior samples (S, K)")
    k = w.shape[1]
    dirs = rng.standard_normal((num_random_directions, k))
    cov = np.cov(w, rowvar=False)
    evals, evecs = np.linalg.eigh(cov)
    dirs = np.vstack([dirs, evecs[:, ::-1][:, : max(k - 1, 1)].T])
    dirs -= dirs.mean(axis=1, keepdims=True)
    norms = np.linalg.norm(dirs, axis=1)
    dirs = dirs[norms > 1e-9] / norms[norms > 1e-9, None]
    best = (None, 0.0, np.inf)
    for u in dirs:
        proj = w @ u
        t = float(np.median(proj))
        upper = proj >= t
        in_g1 = proj >= t + gap / 2
        in_g2 = proj <= t - gap / 2
        p1 = upper.mean()
        # label "G1 preferred" removes G2's weights, and vice versa
        remaining = p1 * _trace_cov(w[~in_g2]) + (1 - p1) * _trace_cov(w[~in_g1])
        if remaining < best[2]:
            best = (u, t, remaining)
    return best[0], best[1], float(best[2])


def _entropy(p: np.ndarray, axis: int) -> np.ndarray:
    p = np.clip(p, 1e-12, 1.0)
    return -np.sum(p * np.log(p), axis=axis)


def group_information(
    posterior_samples, sub_rewards_first, sub_rewards_second, *, alpha: float = 2 / 3, rationality: float = 1.0
) -> np.ndarray:
    """I(y; w) of each candidate group query; ``sub_rewards_*`` are (P, M, K) rollouts."""
    w = np.asarray(posterior_samples, dtype=np.float64)
    lf, ls = group_label_log_probs(w, sub_rewards_first, sub_rewards_second, alpha, rationality)
    pf, ps = np.exp(lf.numpy()), np.exp(ls.numpy())  # (S, P)
    probs = np.stack([pf, ps, np.clip(1.0 - pf - ps, 0.0, 1.0)], axis=-1)
    return _entropy(probs.mean(axis=0), axis=-1) - _entropy(probs, axis=-1).mean(axis=0)


def select_group_query(
    posterior_samples,
    candidates_first,
    candidates_second,
    *,
    alpha: float = 2 / 3,
    rationality: float = 1.0,
    max_samples: int = 1000,
    rng: np.random.Generator | int | None = None,
) -> tuple[int, float]:
    """Index of the most informative of P candidate group queries ((P, M, K) each) and its score."""
    c1 = np.asarray(candidates_first, dtype=np.float64)
    c2 = np.asarray(candidates_second, dtype=np.float64)
    if c1.ndim != 3 or c1.shape != c2.shape or c1.shape[0] < 1:
        raise ValueError("candidate groups must be two (P, M, K) arrays of the same shape, P ≥ 1")
    w = np.asarray(posterior_samples, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] != c1.shape[2]:
        raise ValueError(f"posterior samples {w.shape} and candidates {c1.shape} disagree on K")
    w = _thin(w, max_samples, rng)
    score = group_information(w, c1, c2, alpha=alpha, rationality=rationality)
    best = int(np.argmax(score))
    return best, float(score[best])


def assemble_group_candidates(
    queries,
    weights,
    sub_rewards,
    *,
    num_combinations: int = 512,
    contains=None,
    posterior_samples=None,
    top_pairs: int = 0,
    rationality: float = 1.0,
    rng: np.random.Generator | int | None = None,
):
    """More candidate group queries from the episodes already rolled out (no new episode).

    ``queries`` are the round's proposed :class:`~pbrl.preferences.comparisons.GroupQuery` splits
    aᵀw ≥ b_high / aᵀw ≤ b_low; ``weights`` (P, K) the prompts of every episode at hand and
    ``sub_rewards`` (P, K) their summed sub-rewards. For split i, an episode whose prompt lies on
    the high side is a possible member of G1, one on the low side of G2 (as if its prompt had been
    drawn there), so a split's two groups can be any M of its high-side and any M of its low-side
    episodes, row j of one paired with row j of the other. ``contains`` (w (P, K) → bool (P,)), when
    given, keeps only prompts inside the current feasible set. Returns ``num_combinations`` such
    candidates drawn at random (distinct episodes within a candidate; splits with fewer than M
    episodes on a side give none) as (queries, first (C, M, K), second (C, M, K), rows (C, 2, M)),
    ``rows`` the episode indices of each side. With ``posterior_samples`` and ``top_pairs`` = L,
    half of the candidates are drawn from each split's L (high, low) episode pairs of the largest
    pairwise I(y; w) (:func:`pairwise_information`) instead of from all its episodes: in a large
    set of episodes few random groups would contain the informative pairs.
    """
    from pbrl.preferences.comparisons import GroupQuery

    rng = np.random.default_rng(rng)
    w = np.asarray(weights, dtype=np.float64)
    r = np.asarray(sub_rewards, dtype=np.float64)
    if w.ndim != 2 or r.shape != w.shape:
        raise ValueError(f"weights {w.shape} and sub-rewards {r.shape} must both be (P, K)")
    ok = np.ones(w.shape[0], dtype=bool) if contains is None else np.asarray(contains(w), dtype=bool)
    sides = []
    for q in queries:
        proj = w @ q.normal
        high = np.flatnonzero(ok & (proj >= q.b_high - 1e-9))
        low = np.flatnonzero(ok & (proj <= q.b_low + 1e-9))
        if len(high) >= q.group_size and len(low) >= q.group_size:
            sides.append((q, high, low))
    out_q, rows = [], []
    guided = []  # per split: its top pairs (high index, low index), best first
    if posterior_samples is not None and top_pairs > 0:
        ws = _thin(np.asarray(posterior_samples, dtype=np.float64), 64, rng)  # a cheap pre-screen
        u = rationality * (r @ ws.T)  # (P, S) utilities
        for q, high, low in sides:
            z = u[high][:, None, :] - u[low][None, :, :]  # (A, B, S)
            p = 0.5 * (1.0 + np.tanh(0.5 * z))
            info = _binary_entropy(p.mean(-1)) - _binary_entropy(p).mean(-1)
            order = np.argsort(info, axis=None)[::-1][: max(top_pairs, q.group_size)]
            ia, ib = np.unravel_index(order, info.shape)
            guided.append(np.stack([high[ia], low[ib]], axis=1))
    if sides and num_combinations > 0:
        for n, i in enumerate(rng.integers(len(sides), size=num_combinations)):
            q, high, low = sides[i]
            a = b = None
            if guided and n % 2 == 0:
                pick = guided[i][rng.permutation(len(guided[i]))]
                chosen, used = [], set()
                for x, y in pick:  # M of the top pairs with distinct episodes
                    if x not in used and y not in used:
                        chosen.append((x, y))
                        used.update((x, y))
                    if len(chosen) == q.group_size:
                        break
                if len(chosen) == q.group_size:
                    a, b = np.array([c[0] for c in chosen]), np.array([c[1] for c in chosen])
            if a is None:
                a = rng.choice(high, q.group_size, replace=False)
                b = rng.choice(low, q.group_size, replace=False)
            out_q.append(
                GroupQuery(normal=q.normal, b_high=q.b_high, b_low=q.b_low, weights_first=w[a], weights_second=w[b])
            )
            rows.append((a, b))
    m = queries[0].group_size if queries else 1
    rows = np.asarray(rows, dtype=np.int64).reshape(len(rows), 2, m)
    k = w.shape[1]
    first = r[rows[:, 0]] if len(rows) else np.zeros((0, m, k))
    second = r[rows[:, 1]] if len(rows) else np.zeros((0, m, k))
    return out_q, first, second, rows
