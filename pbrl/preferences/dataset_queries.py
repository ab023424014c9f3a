"""Which episodes of a recorded dataset to show a person next: active queries on logged data.

Offline, the trajectories are fixed – the episodes of an MCAP dataset – so a query is a choice of
episodes, not of weights to roll out at. :func:`suggest_queries` scores candidate queries by the
expected information of their label about w under the posterior of the labels given so far
(:mod:`pbrl.preferences.active`: BALD for pairs, I(y; w) over first / second / skip for groups)
and returns the best ones, in the labels file's query format without a label:

* pairwise: candidate pairs of distinct episodes (all pairs, or ``num_candidates`` random ones in
  a large dataset);
* group (Algorithm 1's split on logged data): the group query generator draws two weight groups on
  either side of a hyperplane, and each weight is answered with the dataset episode recorded at
  the nearest prompt (its ``reward_weights``), distinct episodes within a query.

Queries already in the labels file (by anyone) are not suggested again.
"""

from __future__ import annotations

import numpy as np

from pbrl.preferences.active import group_information, pairwise_information
from pbrl.preferences.group import GroupComparisonLearner, GroupQueryGenerator
from pbrl.preferences.labels_file import DatasetEpisodes, LabelsFile, comparisons_from_labels
from pbrl.preferences.pairwise import PairwiseLearner
from pbrl.preferences.posterior import sample_posterior


def _posterior_samples(dataset, labels, method, learner, rng) -> np.ndarray:
    k = len(dataset.objectives)
    if labels is None or not labels.queries:
        return rng.dirichlet(np.ones(k), size=1000)
    data = comparisons_from_labels(labels, dataset, method)
    if method == "pairwise":
        from pbrl.preferences.bradley_terry import pairwise_log_likelihood, signed_pairwise_differences

        d = signed_pairwise_differences(data)
        ll = lambda w: pairwise_log_likelihood(w, d, learner.rationality).numpy()  # noqa: E731
        cons = None
    else:
        ll_t = learner.log_likelihood(data)
        ll = lambda w: ll_t(w).numpy()  # noqa: E731
        report = learner.constraint_report(data)
        cons = report.constraints if len(report.constraints) else None
    return sample_posterior(
        ll, k, prior_concentration=learner.prior_concentration, constraints=cons, num_particles=1000, rng=rng
    ).samples


def _short_id(dataset: DatasetEpisodes, key: str):
    return int(key.rpartition(":")[2]) if len(dataset.files) == 1 else key


def suggest_queries(
    dataset: DatasetEpisodes,
    labels: LabelsFile | None,
    method: str,
    *,
    num: int = 1,
    group_size: int = 2,
    learner=None,
    num_candidates: int = 2000,
    seed: int = 0,
) -> list[dict]:
    """The ``num`` most informative next queries on ``dataset``'s episodes (see the module docstring).

    Each is ``{"first": [ids], "second": [ids], "information": nats}``, best first."""
    if method not in ("pairwise", "group"):
        raise ValueError(f"queries are pairwise or group, not {method!r}")
    rng = np.random.default_rng(seed)
    if labels is not None and labels.queries:
        group_size = 1 if method == "pairwise" else labels.group_size
    elif method == "pairwise":
        group_size = 1
    keys = sorted(dataset.sub_rewards)
    if len(keys) < 2 * group_size:
        raise ValueError(
            f"dataset {dataset.name} has {len(keys)} episode(s); a query of M={group_size} per side "
            f"needs {2 * group_size}"
        )
    learner = learner or (PairwiseLearner() if method == "pairwise" else GroupComparisonLearner())
    samples = _posterior_samples(dataset, labels, method, learner, rng)
    asked = set()
    if labels is not None:
        for q in labels.queries:
            sides = [frozenset(dataset.resolve(i, labels.path) for i in side) for side in (q.first, q.second)]
            asked.add(frozenset(sides))
    r = np.stack([dataset.sub_rewards[k_] for k_ in keys])
    if method == "pairwise":
        n = len(keys)
        i, j = np.triu_indices(n, k=1)
        if i.size > num_candidates:
            pick = rng.choice(i.size, num_candidates, replace=False)
            i, j = i[pick], j[pick]
        score = pairwise_information(samples, r[i], r[j], learner.rationality)
        cands = [((int(a),), (int(b),), float(s)) for a, b, s in zip(i, j, score)]
    else:
        prompts = np.stack([dataset.reward_weights[k_] for k_ in keys])
        gen = GroupQueryGenerator(len(dataset.objectives), group_size, seed=seed)
        cands_idx = []
        for _ in range(max(num_candidates // 50, 8 * num)):
            q = gen.propose()
            sides = []
            for weights in (q.weights_first, q.weights_second):
                dist = ((weights[:, None, :] - prompts[None]) ** 2).sum(-1)  # (M, episodes)
                chosen = []
                for row in dist:  # nearest prompt, distinct episodes within the query
                    for e in np.argsort(row):
                        if e not in chosen and all(e not in s for s in sides):
                            chosen.append(int(e))
                            break
                sides.append(tuple(chosen))
            cands_idx.append(tuple(sides))
        cands_idx = list(dict.fromkeys(cands_idx))
        r1 = np.stack([r[list(a)] for a, _ in cands_idx])
        r2 = np.stack([r[list(b)] for _, b in cands_idx])
        score = group_information(samples, r1, r2, alpha=learner.alpha, rationality=learner.rationality)
        cands = [(a, b, float(s)) for (a, b), s in zip(cands_idx, score)]
    out, seen = [], set(asked)
    for a, b, s in sorted(cands, key=lambda c: -c[2]):
        key = frozenset((frozenset(keys[x] for x in a), frozenset(keys[x] for x in b)))
        if key in seen:
            continue
        seen.add(key)
        out.append(
            {
                "first": [_short_id(dataset, keys[x]) for x in a],
                "second": [_short_id(dataset, keys[x]) for x in b],
                "information": s,
            }
        )
        if len(out) == num:
            break
    return out
