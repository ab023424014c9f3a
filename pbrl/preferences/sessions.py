"""The interaction loops: query → rollouts at the query's weights → label → update.

A *rollout* function maps weights (n, K) to the summed sub-rewards (n, K) of one trajectory of the
promptable policy per weight (in tests and benchmarks: a
:class:`pbrl.preferences.synthetic.SyntheticSubRewardModel`; in deployment: the simulator). A
*labeller* is a :class:`pbrl.preferences.simulated_users.SimulatedUser` or anything with the same
``label_pair`` / ``label_groups`` methods (e.g. a human-study front end).

Both loops can ask the learner for estimates at checkpoints (numbers of queries) along the way,
so one session of N queries also yields the estimates after its first N' < N queries.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pbrl.preferences.active import assemble_group_candidates, select_group_query, select_pairwise_query
from pbrl.preferences.bradley_terry import pairwise_log_likelihood, signed_pairwise_differences
from pbrl.preferences.comparisons import GroupComparisons, PairwiseComparisons
from pbrl.preferences.estimate import WeightEstimate
from pbrl.preferences.group import GroupComparisonLearner, GroupQueryGenerator
from pbrl.preferences.pairwise import PairwiseLearner, PairwiseQueryGenerator
from pbrl.preferences.posterior import sample_posterior

Rollout = Callable[[np.ndarray], np.ndarray]


class Labeller(Protocol):
    def label_pair(self, r_first, r_second) -> int: ...
    def label_groups(self, group_first, group_second) -> int: ...


@dataclass
class SessionResult:
    """The data collected and the estimates at each checkpoint (with the fit's wall time in s)."""

    data: object
    estimates: dict[int, WeightEstimate] = field(default_factory=dict)
    fit_seconds: dict[int, float] = field(default_factory=dict)


def _rollout_groups(rollout: Rollout, query) -> tuple[np.ndarray, np.ndarray]:
    """A group query's two groups of rollouts: in one call where the rollout function has ``query``
    (e.g. :class:`~pbrl.preferences.policy_rollouts.PolicyRollouts`, whose shared starts need both)."""
    if hasattr(rollout, "query"):
        return rollout.query(query.weights_first, query.weights_second)
    return rollout(query.weights_first), rollout(query.weights_second)


def _rollout_candidates(rollout: Rollout, queries) -> list[tuple[np.ndarray, np.ndarray]]:
    """The candidate group queries of an active round: in one call where the rollout function has
    ``queries`` (a batched env then rolls out every candidate at once)."""
    if hasattr(rollout, "queries"):
        return rollout.queries([(q.weights_first, q.weights_second) for q in queries])
    return [_rollout_groups(rollout, q) for q in queries]


def _refit_due(n: int, last: int, growth: float) -> bool:
    return n >= max(last + 1, math.ceil(last * growth))


def run_pairwise_session(
    learner: PairwiseLearner,
    rollout: Rollout,
    labeller: Labeller,
    num_queries: int,
    *,
    checkpoints: Sequence[int] | None = None,
    active: bool = False,
    pool_size: int = 16,
    refit_growth: float = 1.25,
    num_objectives: int | None = None,
    seed: int | None = None,
    objectives: tuple[str, ...] | None = None,
) -> SessionResult:
    """Collect ``num_queries`` pairwise labels; fit at each checkpoint (default: the end).

    Random queries: one rollout at each of two uniform weights. Active queries: ``pool_size``
    rollouts at uniform weights per round, the pair with the largest BALD score shown; the
    posterior used for selection is refitted when the number of labels has grown by
    ``refit_growth`` (geometric schedule, to bound cost).
    """
    k = num_objectives or (len(objectives) if objectives else None)
    if k is None:
        raise ValueError("give num_objectives or objectives")
    gen = PairwiseQueryGenerator(k, seed=seed)
    rng = np.random.default_rng(None if seed is None else seed + 1)
    cps = sorted(set(checkpoints or [num_queries]))
    data = PairwiseComparisons.empty(k, objectives)
    result = SessionResult(data)
    samples, last_refit = None, 0
    for n in range(1, num_queries + 1):
        if active:
            pool = rollout(gen.candidate_weights(pool_size))
            if data.num_labelled > 0 and (samples is None or _refit_due(data.num_labelled, last_refit, refit_growth)):
                d = signed_pairwise_differences(data)
                post = sample_posterior(
                    lambda w: pairwise_log_likelihood(w, d, learner.rationality).numpy(),
                    k,
                    prior_concentration=learner.prior_concentration,
                    num_particles=1000,
                    rng=rng,
                )
                samples, last_refit = post.samples, data.num_labelled
            if samples is None:
                i, j = 0, 1
            else:
                i, j, _ = select_pairwise_query(samples, pool, learner.rationality, rng=rng)
            r1, r2 = pool[i], pool[j]
        else:
            w1, w2 = gen.propose()
            r1, r2 = rollout(np.stack([w1, w2]))
        data = data.append(r1, r2, labeller.label_pair(r1, r2))
        if n in cps and data.num_labelled > 0:
            t = time.perf_counter()
            result.estimates[n] = learner.fit(data)
            result.fit_seconds[n] = time.perf_counter() - t
    result.data = data
    return result


def run_group_session(
    learner: GroupComparisonLearner,
    rollout: Rollout,
    labeller: Labeller,
    num_queries: int,
    group_size: int,
    *,
    checkpoints: Sequence[int] | None = None,
    active: bool = False,
    num_candidates: int = 6,
    recombine: int = 0,
    carry_over: bool = False,
    top_pairs: int = 0,
    gap: float = 0.1,
    num_objectives: int | None = None,
    seed: int | None = None,
    objectives: tuple[str, ...] | None = None,
) -> SessionResult:
    """Run Algorithm 1 for ``num_queries`` group comparisons of ``group_size`` rollouts each.

    Each round: the generator draws two weight groups inside the current feasible set, the policy
    is rolled out at the 2M weights, the labeller labels the group pair, the constraint buffer is
    rebuilt. Active: ``num_candidates`` group queries are rolled out (one split proposed from the
    posterior, the rest random) and the one with the largest I(y; w) is shown. ``recombine`` > 0 also
    scores that many queries assembled from the round's episodes
    (:func:`~pbrl.preferences.active.assemble_group_candidates`; with ``carry_over`` from every episode
    not yet shown, ``top_pairs`` guiding half of them); off by default: it did not raise the urgent
    user's cosine on the trained demo policy (docs/weight_inference.md).
    """
    k = num_objectives or (len(objectives) if objectives else None)
    if k is None:
        raise ValueError("give num_objectives or objectives")
    gen = GroupQueryGenerator(k, group_size, gap=gap, seed=seed)
    rng = np.random.default_rng(None if seed is None else seed + 1)
    cps = sorted(set(checkpoints or [num_queries]))
    data = GroupComparisons.empty(k, group_size, objectives)
    result = SessionResult(data)
    bank_w = bank_r = None  # recombine: episodes rolled out and not yet shown (prompts, sub-rewards)
    for n in range(1, num_queries + 1):
        constraints = learner.constraint_report(data).constraints if len(data) else None
        if constraints is not None and len(constraints) == 0:
            constraints = None
        if active and data.num_labelled > 0:
            ll = learner.log_likelihood(data)
            post = sample_posterior(
                lambda w: ll(w).numpy(),
                k,
                prior_concentration=learner.prior_concentration,
                constraints=constraints,
                num_particles=1000,
                rng=rng,
            )
            queries = [gen.propose(constraints, posterior_samples=post.samples, active=True)]
            queries += [gen.propose(constraints) for _ in range(num_candidates - 1)]
            pairs = _rollout_candidates(rollout, queries)
            r1s, r2s = np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])
            if recombine > 0:
                new_w = np.concatenate([w for q in queries for w in (q.weights_first, q.weights_second)])
                new_r = np.concatenate([r for p in pairs for r in p])
                bank_w = new_w if bank_w is None else np.concatenate([bank_w, new_w])
                bank_r = new_r if bank_r is None else np.concatenate([bank_r, new_r])
                extra_q, e1, e2, rows = assemble_group_candidates(
                    queries,
                    bank_w,
                    bank_r,
                    num_combinations=recombine,
                    contains=None if constraints is None else constraints.contains,
                    posterior_samples=post.samples,
                    top_pairs=top_pairs,
                    rationality=learner.rationality,
                    rng=rng,
                )
                offset = len(bank_w) - len(new_w)
                own = offset + np.arange(len(new_w)).reshape(len(queries), 2, group_size)
                all_q, r1s, r2s = queries + extra_q, np.concatenate([r1s, e1]), np.concatenate([r2s, e2])
                all_rows = np.concatenate([own, rows])
            else:
                all_q = queries
            best, _ = select_group_query(
                post.samples, r1s, r2s, alpha=learner.alpha, rationality=learner.rationality, rng=rng
            )
            query, r1, r2 = all_q[best], r1s[best], r2s[best]
            if recombine > 0:
                keep = np.ones(len(bank_w), dtype=bool)
                if carry_over:
                    keep[all_rows[best].ravel()] = False  # an episode is shown once
                else:
                    keep[:] = False
                bank_w, bank_r = bank_w[keep], bank_r[keep]
        else:
            query = gen.propose(constraints)
            r1, r2 = _rollout_groups(rollout, query)
        data = data.append(r1, r2, labeller.label_groups(r1, r2), query)
        if n in cps and (data.num_labelled > 0 or learner.informative_skips):
            t = time.perf_counter()
            result.estimates[n] = learner.fit(data)
            result.fit_seconds[n] = time.perf_counter() - t
    result.data = data
    return result
