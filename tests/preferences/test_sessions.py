import numpy as np
import pytest

from pbrl.preferences.comparisons import SKIP, GroupComparisons
from pbrl.preferences.group import GroupComparisonLearner
from pbrl.preferences.metrics import cosine_similarity
from pbrl.preferences.pairwise import PairwiseLearner
from pbrl.preferences.scenarios import load_scenarios
from pbrl.preferences.sessions import run_group_session, run_pairwise_session
from pbrl.preferences.simulated_users import SimulatedUser
from pbrl.preferences.synthetic import fleenav_model, objectnav_model


def test_active_group_session_runs_algorithm_1():
    model = objectnav_model()
    rng = np.random.default_rng(0)
    user = SimulatedUser(load_scenarios()[0].expert_weights, seed=0)
    learner = GroupComparisonLearner(estimator="posterior_mean", num_particles=500)
    res = run_group_session(
        learner,
        lambda w: model.sample(w, rng),
        user,
        6,
        5,
        active=True,
        num_candidates=3,
        checkpoints=[3, 6],
        seed=0,
        objectives=model.objectives,
    )
    assert len(res.data) == 6 and res.data.queries is not None and len(res.data.queries) == 6
    assert res.data.sub_rewards_first.shape == (6, 5, 5)
    est = res.estimates[6]
    assert est.info["guarantee_holds"] and est.info["constraints"].contains(est.weights, tol=1e-6)
    # rollouts were made at the query's weights: group 1's weights lie on the upper side
    for q in res.data.queries:
        assert np.all(q.weights_first @ q.normal >= q.b_high - 1e-9)


def test_fleenav_pairwise_recovers_the_papers_quiet_operation_weights():
    """K = 3 end to end; tolerance: cosine ≥ 0.9 after 300 comparisons."""
    model = fleenav_model()
    w_star = {s.key: s for s in load_scenarios("fleenav")}["quiet_operation"].expert_weights  # [0, .3, .7]
    rng = np.random.default_rng(1)
    res = run_pairwise_session(
        PairwiseLearner(),
        lambda w: model.sample(w, rng),
        SimulatedUser(w_star, seed=1),
        300,
        seed=1,
        objectives=model.objectives,
    )
    assert cosine_similarity(res.estimates[300].weights, w_star) >= 0.9


def test_informative_skips_use_skipped_queries():
    rng = np.random.default_rng(2)
    r1, r2 = rng.normal(size=(4, 2, 3)), rng.normal(size=(4, 2, 3))
    data = GroupComparisons(r1, r2, [SKIP] * 4)
    with pytest.raises(ValueError, match="skipped"):
        GroupComparisonLearner(estimator="mle").fit(data)  # the paper's estimator drops skips
    with pytest.raises(ValueError, match="skipped"):
        GroupComparisonLearner(informative_skips=False).fit(data)
    est = GroupComparisonLearner(informative_skips=True, estimator="posterior_mean", num_particles=500).fit(data)
    assert est.weights.sum() == pytest.approx(1) and est.num_skipped == 4
    default = GroupComparisonLearner(num_particles=500)  # the default uses them
    assert default.informative_skips and default.estimator == "posterior_mean"
    np.testing.assert_allclose(default.fit(data).weights, est.weights)
    # skipped queries move the estimate: a skip says the two groups look alike to the user
    labelled = GroupComparisons(r1, r2, [1, SKIP, SKIP, SKIP])
    dropped = GroupComparisonLearner(informative_skips=False, num_particles=500).fit(labelled).weights
    used = GroupComparisonLearner(num_particles=500).fit(labelled).weights
    assert np.abs(dropped - used).max() > 0.01
    assert not GroupComparisonLearner(likelihood="pairs").informative_skips
    with pytest.raises(ValueError, match="alpha_rule"):
        GroupComparisonLearner(informative_skips=True, likelihood="pairs")
