"""Preference data sets: pairwise comparisons S = {(τ_i1, τ_i2, y_i)} and group comparisons.

A trajectory enters only through its summed sub-reward vector r(τ) = Σ_t r(s_t, a_t) ∈ R^K
(paper Sec. 3.3), so the data sets hold arrays of those vectors plus labels:

* label 1 (:data:`PREFER_FIRST`): the first trajectory / group is preferred (the paper's y = 1);
* label 0 (:data:`PREFER_SECOND`): the second one is preferred (y = 0);
* label −1 (:data:`SKIP`): the user skipped an indistinguishable query (the paper lets users skip
  instead of declaring ties). The paper's likelihoods ignore skipped queries; the default group
  learner counts them (``informative_skips``, :mod:`pbrl.preferences.bradley_terry`).

Construction validates shapes, K and finiteness and raises ``ValueError`` naming the problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PREFER_FIRST = 1
PREFER_SECOND = 0
SKIP = -1
_LABELS = (PREFER_FIRST, PREFER_SECOND, SKIP)


def validate_sub_rewards(x, name: str, *, ndim: int, num_objectives: int | None = None) -> np.ndarray:
    """Check an array of summed sub-reward vectors: right rank, right K, all finite."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions (last = K objectives), got shape {a.shape}")
    if num_objectives is not None and a.shape[-1] != num_objectives:
        raise ValueError(f"{name} has K={a.shape[-1]} objectives but K={num_objectives} was expected")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0].tolist()
        raise ValueError(f"{name} contains non-finite sub-rewards (NaN or inf), first at index {bad}")
    return a


def validate_labels(y, n: int, name: str = "labels") -> np.ndarray:
    """Check labels: one per query, each 1 (first preferred), 0 (second) or −1 (skip)."""
    arr = np.asarray(y)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ValueError(f"{name} must be a vector of {n} labels (one per query), got shape {arr.shape}")
    if arr.size and not np.all(np.isin(arr, _LABELS)):
        bad = sorted({float(v) for v in arr[~np.isin(arr, _LABELS)]})
        raise ValueError(f"{name} must be 1 (first preferred), 0 (second preferred) or -1 (skip); got {bad}")
    return arr.astype(np.int64)


def _validate_comparisons(data, ndim: int):
    """Checked (first, second, labels) of a comparison set: K = last axis, same shapes, N labels."""
    k = len(data.objectives) if data.objectives is not None else None
    r1 = validate_sub_rewards(data.sub_rewards_first, "sub_rewards_first", ndim=ndim, num_objectives=k)
    r2 = validate_sub_rewards(data.sub_rewards_second, "sub_rewards_second", ndim=ndim, num_objectives=r1.shape[-1])
    if r1.shape != r2.shape:
        raise ValueError(f"sub_rewards_first {r1.shape} and sub_rewards_second {r2.shape} differ in shape")
    return r1, r2, validate_labels(data.labels, r1.shape[0])


class _LabelledQueries:
    """What both comparison sets share: one label per query, skips counted apart."""

    labels: np.ndarray

    def __len__(self) -> int:
        return self.labels.shape[0]

    @property
    def num_labelled(self) -> int:
        return int(np.sum(self.labels != SKIP))


@dataclass(frozen=True)
class PairwiseComparisons(_LabelledQueries):
    """N pairwise queries: r(τ_i1), r(τ_i2) (each (N, K)) and labels y_i ∈ {1, 0, −1}."""

    sub_rewards_first: np.ndarray
    sub_rewards_second: np.ndarray
    labels: np.ndarray
    objectives: tuple[str, ...] | None = None

    def __post_init__(self):
        r1, r2, y = _validate_comparisons(self, ndim=2)
        object.__setattr__(self, "sub_rewards_first", r1)
        object.__setattr__(self, "sub_rewards_second", r2)
        object.__setattr__(self, "labels", y)

    @property
    def num_objectives(self) -> int:
        return self.sub_rewards_first.shape[1]

    def append(self, r_first, r_second, label: int) -> PairwiseComparisons:
        """A new data set with one more query appended."""
        return PairwiseComparisons(
            np.vstack([self.sub_rewards_first, np.reshape(r_first, (1, -1))]),
            np.vstack([self.sub_rewards_second, np.reshape(r_second, (1, -1))]),
            np.append(self.labels, label),
            self.objectives,
        )

    @classmethod
    def empty(cls, num_objectives: int, objectives: tuple[str, ...] | None = None) -> PairwiseComparisons:
        z = np.zeros((0, num_objectives))
        return cls(z, z.copy(), np.zeros(0, dtype=np.int64), objectives)


@dataclass(frozen=True)
class GroupQuery:
    """One group comparison of Algorithm 1: two weight groups split by the hyperplane aᵀw = b.

    G1 = {w ∈ Δ_K : aᵀw ≥ b_high}, G2 = {w ∈ Δ_K : aᵀw ≤ b_low}, b_high > b_low (the paper's
    b1, b2 with b1 − b2 > 0). ``weights_first`` / ``weights_second`` (M, K) are the weights drawn
    from G1 / G2 at which the caller must roll out the policy, one trajectory per weight. (The
    half-space a label adds is computed from the rollouts' sub-rewards, see
    :func:`pbrl.preferences.group.group_constraint`; the query records where they came from.)
    """

    normal: np.ndarray
    b_high: float
    b_low: float
    weights_first: np.ndarray
    weights_second: np.ndarray

    def __post_init__(self):
        a = np.asarray(self.normal, dtype=np.float64)
        if not self.b_high > self.b_low:
            raise ValueError(f"b_high ({self.b_high}) must exceed b_low ({self.b_low})")
        w1 = np.asarray(self.weights_first, dtype=np.float64)
        w2 = np.asarray(self.weights_second, dtype=np.float64)
        if w1.shape != w2.shape or w1.ndim != 2 or w1.shape[1] != a.shape[0]:
            raise ValueError("weights_first and weights_second must both be (M, K) with K = len(normal)")
        object.__setattr__(self, "normal", a)
        object.__setattr__(self, "weights_first", w1)
        object.__setattr__(self, "weights_second", w2)

    @property
    def group_size(self) -> int:
        return self.weights_first.shape[0]


@dataclass(frozen=True)
class GroupComparisons(_LabelledQueries):
    """N group queries: sub-rewards of both groups ((N, M, K) each), labels, optional queries.

    Pair j of query n is (τ¹_{n,j}, τ²_{n,j}) – the j-th rollout of each group – as in the paired
    construction of Supplementary A. ``queries`` (one :class:`GroupQuery` per row, optional)
    record the weight groups the rollouts were made at.
    """

    sub_rewards_first: np.ndarray
    sub_rewards_second: np.ndarray
    labels: np.ndarray
    queries: tuple[GroupQuery, ...] | None = None
    objectives: tuple[str, ...] | None = None

    def __post_init__(self):
        r1, r2, y = _validate_comparisons(self, ndim=3)
        q = self.queries
        if q is not None:
            q = tuple(q)
            if len(q) != r1.shape[0]:
                raise ValueError(f"{len(q)} queries given for {r1.shape[0]} group comparisons")
            for i, qi in enumerate(q):
                if qi.normal.shape[0] != r1.shape[2] or qi.group_size != r1.shape[1]:
                    raise ValueError(
                        f"query {i} has K={qi.normal.shape[0]}, M={qi.group_size} but the "
                        f"sub-rewards have K={r1.shape[2]}, M={r1.shape[1]}"
                    )
        object.__setattr__(self, "sub_rewards_first", r1)
        object.__setattr__(self, "sub_rewards_second", r2)
        object.__setattr__(self, "labels", y)
        object.__setattr__(self, "queries", q)

    @property
    def num_objectives(self) -> int:
        return self.sub_rewards_first.shape[2]

    @property
    def group_size(self) -> int:
        return self.sub_rewards_first.shape[1]

    def append(self, r_first, r_second, label: int, query: GroupQuery | None = None) -> GroupComparisons:
        """A new data set with one more group comparison appended."""
        r1 = np.asarray(r_first, dtype=np.float64)[None]
        r2 = np.asarray(r_second, dtype=np.float64)[None]
        if len(self) == 0:
            s1, s2 = r1, r2
        else:
            s1 = np.concatenate([self.sub_rewards_first, r1])
            s2 = np.concatenate([self.sub_rewards_second, r2])
        has_queries = self.queries is not None or len(self) == 0
        if query is None:
            if self.queries:
                raise ValueError("either every group comparison carries its query or none does")
            queries = None
        elif not has_queries:
            raise ValueError("either every group comparison carries its query or none does")
        else:
            queries = (*(self.queries or ()), query)
        return GroupComparisons(s1, s2, np.append(self.labels, label), queries, self.objectives)

    @classmethod
    def empty(cls, num_objectives: int, group_size: int, objectives: tuple[str, ...] | None = None) -> GroupComparisons:
        z = np.zeros((0, group_size, num_objectives))
        return cls(z, z.copy(), np.zeros(0, dtype=np.int64), None, objectives)
