"""Active group queries assembled from a round's episodes (recombine / carry_over)."""

import numpy as np
import pytest

from pbrl.preferences.active import assemble_group_candidates, select_group_query
from pbrl.preferences.comparisons import GroupQuery
from pbrl.preferences.constraints import ConstraintSet, HalfSpace
from pbrl.preferences.group import GroupComparisonLearner
from pbrl.preferences.scenarios import load_scenarios
from pbrl.preferences.sessions import run_group_session
from pbrl.preferences.simulated_users import SimulatedUser
from pbrl.preferences.synthetic import objectnav_model

E = np.eye(3)


def split_on_first_objective(m=1):
    """G1 = {w_1 ≥ 0.55}, G2 = {w_1 ≤ 0.45} on Δ_3."""
    return GroupQuery(
        normal=np.array([1.0, 0.0, 0.0]),
        b_high=0.55,
        b_low=0.45,
        weights_first=np.tile([0.8, 0.1, 0.1], (m, 1)),
        weights_second=np.tile([0.1, 0.8, 0.1], (m, 1)),
    )


def test_assembled_groups_keep_each_side_of_the_split():
    rng = np.random.default_rng(0)
    w = rng.dirichlet([1, 1, 1], 40)
    r = rng.standard_normal((40, 3))
    q = split_on_first_objective(m=2)
    qs, first, second, rows = assemble_group_candidates([q], w, r, num_combinations=200, rng=0)
    assert len(qs) == 200 and first.shape == second.shape == (200, 2, 3) and rows.shape == (200, 2, 2)
    high, low = set(np.flatnonzero(w[:, 0] >= 0.55)), set(np.flatnonzero(w[:, 0] <= 0.45))
    for cand, (a, b), r1, r2 in zip(qs, rows, first, second):
        assert set(a) <= high and set(b) <= low and len(set(a) | set(b)) == 4  # distinct episodes
        np.testing.assert_array_equal(cand.weights_first, w[a])  # the query records the episodes' prompts
        np.testing.assert_array_equal(r1, r[a])
        np.testing.assert_array_equal(r2, r[b])
        assert cand.b_high == q.b_high and np.array_equal(cand.normal, q.normal)


def test_assembly_respects_the_feasible_set_and_needs_m_per_side():
    w = np.array([[0.9, 0.05, 0.05], [0.7, 0.3, 0.0], [0.1, 0.1, 0.8], [0.2, 0.8, 0.0]])
    r = np.arange(12.0).reshape(4, 3)
    q = split_on_first_objective(m=1)
    feasible = ConstraintSet(3).with_halfspace(HalfSpace(np.array([0.0, -1.0, 0.0]), -0.5))  # w_2 ≤ 0.5
    _, _, _, rows = assemble_group_candidates([q], w, r, num_combinations=50, contains=feasible.contains, rng=0)
    assert set(rows[:, 0, 0]) == {0, 1} and set(rows[:, 1, 0]) == {2}  # episode 3 (w_2 = 0.8) is left out
    # two episodes per group needed, one on the low side: no candidate
    qs, first, _, rows = assemble_group_candidates(
        [split_on_first_objective(m=2)], w, r, num_combinations=50, contains=feasible.contains, rng=0
    )
    assert qs == [] and first.shape == (0, 2, 3) and rows.shape[0] == 0
    with pytest.raises(ValueError, match="must both be"):
        assemble_group_candidates([q], w, r[:3])


def test_assembly_finds_the_pairing_the_proposed_queries_missed():
    # hypotheses: w near e1 or near e2. Episodes 0, 1 (high side) and 2, 3 (low side) were rolled out as
    # the queries (0 vs 3) and (1 vs 2), each of which only one hypothesis is sure about; (1 vs 3) splits them.
    samples = np.vstack([np.tile([0.9, 0.05, 0.05], (50, 1)), np.tile([0.05, 0.9, 0.05], (50, 1))])
    w = np.array([[0.8, 0.1, 0.1], [0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.2, 0.7, 0.1]])
    r = np.array([[0.0, 0.0, 4.0], [0.0, 4.0, 0.0], [0.0, 0.0, 4.0], [4.0, 0.0, 0.0]])
    q = split_on_first_objective(m=1)
    proposed_first, proposed_second = r[[0, 1]][:, None], r[[3, 2]][:, None]
    _, proposed_score = select_group_query(samples, proposed_first, proposed_second)
    qs, first, second, rows = assemble_group_candidates([q], w, r, num_combinations=64, rng=0)
    best, score = select_group_query(samples, first, second)
    assert tuple(rows[best].ravel()) == (1, 3)  # (0, 4, 0) vs (4, 0, 0): e1 users prefer 3, e2 users prefer 1
    assert score > 0.5 and score > proposed_score + 0.2


@pytest.mark.parametrize("carry_over", [False, True])
def test_recombined_session_shows_split_consistent_groups(carry_over):
    model = objectnav_model()
    rng = np.random.default_rng(0)
    sc = load_scenarios()[0]
    user = SimulatedUser(sc.expert_weights, seed=0)
    res = run_group_session(
        GroupComparisonLearner(num_particles=300),
        lambda w: model.sample(w, rng),
        user,
        8,
        2,
        active=True,
        num_candidates=3,
        recombine=64,
        carry_over=carry_over,
        seed=0,
        objectives=model.objectives,
    )
    assert len(res.data) == 8 and len(res.data.queries) == 8
    for q in res.data.queries:
        assert np.all(q.weights_first @ q.normal >= q.b_high - 1e-9)
        assert np.all(q.weights_second @ q.normal <= q.b_low + 1e-9)
    if carry_over:  # an episode is shown at most once (every synthetic episode's vector is distinct)
        shown = np.concatenate([res.data.sub_rewards_first.reshape(-1, 5), res.data.sub_rewards_second.reshape(-1, 5)])
        assert len(np.unique(shown, axis=0)) == len(shown)


def test_top_pairs_put_the_most_informative_pairs_into_candidates():
    # 30 episodes a side, one (high 0, low 0) pair separates the hypotheses; random groups rarely hold it
    samples = np.vstack([np.tile([0.9, 0.05, 0.05], (50, 1)), np.tile([0.05, 0.9, 0.05], (50, 1))])
    w = np.vstack([np.tile([0.8, 0.1, 0.1], (30, 1)), np.tile([0.1, 0.8, 0.1], (30, 1))])
    r = np.tile([0.0, 0.0, 1.0], (60, 1))
    r[0], r[30] = [0.0, 4.0, 0.0], [4.0, 0.0, 0.0]
    q = split_on_first_objective(m=1)
    _, _, _, plain = assemble_group_candidates([q], w, r, num_combinations=20, rng=0)
    _, first, second, rows = assemble_group_candidates(
        [q], w, r, num_combinations=20, posterior_samples=samples, top_pairs=1, rng=0
    )
    assert not any(tuple(x.ravel()) == (0, 30) for x in plain)
    assert sum(tuple(x.ravel()) == (0, 30) for x in rows) == 10  # every guided candidate (half of them)
    best, score = select_group_query(samples, first, second)
    assert tuple(rows[best].ravel()) == (0, 30) and score > 0.5
