import itertools
import math

import numpy as np
import pytest
import torch

from pbrl.preferences.bradley_terry import group_label_log_probs, group_log_likelihood, required_count
from pbrl.preferences.comparisons import PREFER_FIRST, PREFER_SECOND, SKIP, GroupComparisons
from pbrl.preferences.constraints import ConstraintSet
from pbrl.preferences.group import GroupComparisonLearner, GroupQueryGenerator, group_constraint
from pbrl.preferences.group_guarantee import group_size_bound, guarantee_holds
from pbrl.preferences.metrics import cosine_similarity
from pbrl.preferences.scenarios import load_scenarios
from pbrl.preferences.sessions import run_group_session
from pbrl.preferences.simulated_users import SimulatedUser
from pbrl.preferences.synthetic import objectnav_model


# ---- Theorem 1 -------------------------------------------------------------------------------
def test_theorem1_paper_worked_example():
    bound = group_size_bound(2 / 3, 0.05)
    assert bound == pytest.approx(4.996, abs=5e-4)
    assert guarantee_holds(5, 2 / 3, 0.05) and not guarantee_holds(4, 2 / 3, 0.05)
    assert not guarantee_holds(2, 2 / 3, 0.05)


def test_theorem1_formula_and_edge_cases():
    # hand evaluation: (-log d - 1/2) / (a(1 + 0.7) - 1 - (1-a)log(1-a))
    a, d = 0.8, 0.01
    expected = (-math.log(d) - 0.5) / (a * 1.7 - 1 - (1 - a) * math.log(1 - a))
    assert group_size_bound(a, d) == pytest.approx(expected)
    assert group_size_bound(2 / 3, 0.01) > group_size_bound(2 / 3, 0.05)  # stricter δ needs larger M
    assert group_size_bound(1.0, 0.05) == pytest.approx((-math.log(0.05) - 0.5) / 0.7)
    assert group_size_bound(0.51, 0.05, c=0.1) == math.inf  # denominator ≤ 0
    assert group_size_bound(2 / 3, 0.7) == 0.0  # δ > e^{-1/2}
    with pytest.raises(ValueError, match="α"):
        group_size_bound(0.5, 0.05)
    with pytest.raises(ValueError, match="δ"):
        group_size_bound(2 / 3, 0.0)
    with pytest.raises(ValueError, match="positive integer"):
        guarantee_holds(2.5, 2 / 3, 0.05)


# ---- likelihoods -----------------------------------------------------------------------------
def test_alpha_rule_probabilities_match_enumeration():
    rng = np.random.default_rng(0)
    m, k = 4, 3
    r1, r2 = rng.normal(size=(1, m, k)), rng.normal(size=(1, m, k))
    w = np.array([0.5, 0.3, 0.2])
    p = 1 / (1 + np.exp(-(r1[0] - r2[0]) @ w))
    need = required_count(m, 2 / 3)  # 3 of 4
    pf = ps = 0.0
    for wins in itertools.product([0, 1], repeat=m):
        prob = np.prod([pj if x else 1 - pj for pj, x in zip(p, wins)])
        pf += prob * (sum(wins) >= need)
        ps += prob * (m - sum(wins) >= need)
    lf, ls = group_label_log_probs(w, r1, r2, 2 / 3)
    assert math.exp(lf.item()) == pytest.approx(pf) and math.exp(ls.item()) == pytest.approx(ps)


def test_alpha_rule_with_two_pairs_is_bradley_terry_on_the_summed_difference():
    rng = np.random.default_rng(1)
    r1, r2 = rng.normal(size=(6, 2, 5)), rng.normal(size=(6, 2, 5))
    y = np.array([1, 0, 1, 1, 0, 1])
    data = GroupComparisons(r1, r2, y)
    w = rng.dirichlet(np.ones(5), size=3)
    ll = group_log_likelihood(w, data).numpy()
    z = np.einsum("sk,nk->sn", w, (r1 - r2).sum(1)) * np.where(y == 1, 1, -1)
    np.testing.assert_allclose(ll, -np.logaddexp(0, -z).sum(1), rtol=1e-10)


# ---- constraints -----------------------------------------------------------------------------
def test_group_constraint_keeps_the_side_of_the_preferred_group():
    r1 = np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    r2 = np.array([[0.0, 2.0, 0.0], [0.0, 2.0, 0.0]])
    hs = group_constraint(r1, r2, PREFER_FIRST)
    cs = ConstraintSet(3, [hs])
    assert cs.contains([1.0, 0.0, 0.0]) and not cs.contains([0.0, 1.0, 0.0])
    # removed: w with logit wᵀd̄ ≤ -0.7, i.e. 2 w1 - 2 w2 ≤ -0.7
    assert cs.contains([0.3, 0.6, 0.1]) and not cs.contains([0.2, 0.6, 0.2])
    hs2 = group_constraint(r1, r2, PREFER_SECOND)
    assert ConstraintSet(3, [hs2]).contains([0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="skipped"):
        group_constraint(r1, r2, SKIP)


def test_constraints_only_when_theorem1_holds():
    rng = np.random.default_rng(2)
    for m, expect in [(2, False), (5, True)]:
        r1, r2 = rng.normal(size=(3, m, 5)), rng.normal(size=(3, m, 5))
        r1[..., 0] += 3
        data = GroupComparisons(r1, r2, [1, 1, 1])
        report = GroupComparisonLearner().constraint_report(data)
        assert report.guarantee is expect
        assert (len(report.constraints) > 0) is expect
    # a lax δ (bound 0: every M qualifies) makes M = 2 labels constraints too
    lax = GroupComparisonLearner(delta=0.9).constraint_report(GroupComparisons(r1[:, :2], r2[:, :2], [1, 1, 1]))
    assert lax.guarantee and len(lax.constraints) == 3


def test_contradicting_label_is_not_added():
    # group 1 beats group 2 by 1.0 on every objective, so wᵀd̄ = 1 for every w ∈ Δ_K; a user
    # who prefers group 2 contradicts every weight vector: the constraint -wᵀd̄ ≥ -κ is empty.
    r1, r2 = np.ones((2, 5, 3)), np.zeros((2, 5, 3))
    data = GroupComparisons(r1, r2, [PREFER_FIRST, PREFER_SECOND])
    report = GroupComparisonLearner(margin=0.1).constraint_report(data)
    assert report.used == (0,) and report.conflicting == (1,)
    est = GroupComparisonLearner(margin=0.1).fit(data)
    assert est.info["conflicting_queries"] == (1,) and est.weights.sum() == pytest.approx(1)


# ---- query generator -------------------------------------------------------------------------
def test_query_generator_groups_lie_on_both_sides_of_the_hyperplane():
    gen = GroupQueryGenerator(5, 4, gap=0.1, seed=0)
    q = gen.propose()
    assert q.b_high - q.b_low == pytest.approx(0.5)
    assert q.normal.sum() == pytest.approx(0.0, abs=1e-12)  # direction inside the simplex's plane
    assert np.all(q.weights_first @ q.normal >= q.b_high - 1e-9)
    assert np.all(q.weights_second @ q.normal <= q.b_low + 1e-9)
    np.testing.assert_allclose(q.weights_first.sum(1), 1)
    assert q.weights_first.shape == (4, 5)


def test_query_generator_respects_the_feasible_set():
    hs = group_constraint(np.array([[1.0, 0, 0, 0, 0]]), np.zeros((1, 5)), PREFER_FIRST, margin=-0.4)
    cs = ConstraintSet(5, [hs])  # w1 >= 0.4
    q = GroupQueryGenerator(5, 3, seed=1).propose(cs)
    assert np.all(q.weights_first[:, 0] >= 0.4 - 1e-9) and np.all(q.weights_second[:, 0] >= 0.4 - 1e-9)


# ---- recovery from simulated users -------------------------------------------------------------
def _session(sc, m, n, seed, **learner_kw):
    model = objectnav_model()
    rng = np.random.default_rng(100 + seed)
    user = SimulatedUser(sc.expert_weights, rationality=1.0, seed=seed)
    learner = GroupComparisonLearner(**learner_kw)
    res = run_group_session(learner, lambda w: model.sample(w, rng), user, n, m, seed=seed, objectives=model.objectives)
    return res.estimates[n], res


def test_group_m2_n25_recovers_weights():
    """Tolerance: M=2, N=25, posterior mean: mean cosine over the five scenarios ≥ 0.85."""
    sims = [
        cosine_similarity(
            _session(sc, 2, 25, i, estimator="posterior_mean", num_particles=1000)[0].weights, sc.expert_weights
        )
        for i, sc in enumerate(load_scenarios())
    ]
    assert np.mean(sims) >= 0.85, sims


def test_group_m5_n10_adds_constraints_and_recovers_weights():
    """Tolerance: M=5, N=10, constrained MLE: mean cosine ≥ 0.75; w* kept by ≥ 3 of 5 constraint sets."""
    sims, kept, used = [], 0, 0
    for i, sc in enumerate(load_scenarios()):
        est, res = _session(sc, 5, 10, i, estimator="mle")
        sims.append(cosine_similarity(est.weights, sc.expert_weights))
        cs = est.info["constraints"]
        kept += bool(cs.contains(sc.expert_weights))
        used += len(est.info["used_queries"])
        assert est.info["guarantee_holds"]
        assert cs.contains(est.weights, tol=1e-6)
    assert used > 0 and kept >= 3
    assert np.mean(sims) >= 0.75, sims


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="empty dataset"):
        GroupComparisonLearner().fit(GroupComparisons.empty(5, 2))
    with pytest.raises(ValueError, match="skipped"):  # the paper's MLE drops skipped queries
        GroupComparisonLearner(estimator="mle").fit(GroupComparisons(np.zeros((1, 2, 3)), np.ones((1, 2, 3)), [SKIP]))
    with pytest.raises(ValueError, match="non-finite"):
        GroupComparisons(np.full((1, 2, 3), np.inf), np.ones((1, 2, 3)), [1])
    with pytest.raises(ValueError, match="K=3 objectives but K=5"):
        GroupComparisons(np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), [1], objectives=objectnav_model().objectives)
    with pytest.raises(ValueError, match="α"):
        GroupComparisonLearner(alpha=0.4)
    with pytest.raises(ValueError, match="likelihood"):
        GroupComparisonLearner(likelihood="mean")


@pytest.mark.parametrize(
    "m, kw", [(2, {}), (5, {"use_constraints": False}), (3, {"likelihood": "pairs"}), (3, {"informative_skips": True})]
)
def test_mle_is_the_maximum_of_the_likelihood(m, kw):
    """The constrained-MLE solver must beat every random point of Δ_K (no stuck optimiser)."""
    rng = np.random.default_rng(7)
    model = objectnav_model()
    user = SimulatedUser(load_scenarios()[3].expert_weights, seed=7)
    r1 = model.sample(rng.dirichlet(np.ones(5), size=(12, m)), rng)
    r2 = model.sample(rng.dirichlet(np.ones(5), size=(12, m)), rng)
    labels = [user.label_groups(a, b) for a, b in zip(r1, r2)]
    data = GroupComparisons(r1, r2, labels)
    learner = GroupComparisonLearner(estimator="mle", **kw)
    est = learner.fit(data)
    ll = learner.log_likelihood(data)
    w = torch.tensor(est.weights, requires_grad=True)
    ll(w.unsqueeze(0))[0].backward()
    assert torch.all(torch.isfinite(w.grad))
    others = ll(rng.dirichlet(np.ones(5), size=500)).numpy()
    assert est.log_likelihood >= others.max() - 1e-6
