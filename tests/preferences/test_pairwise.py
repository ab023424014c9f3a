import numpy as np
import pytest

from pbrl.preferences.comparisons import SKIP, PairwiseComparisons
from pbrl.preferences.estimate import WeightLearner
from pbrl.preferences.metrics import cosine_similarity, gini_index
from pbrl.preferences.pairwise import PairwiseLearner, PairwiseQueryGenerator
from pbrl.preferences.scenarios import load_scenarios
from pbrl.preferences.simulated_users import SimulatedUser
from pbrl.preferences.synthetic import objectnav_model


def make_data(w_star, n, seed, skip_margin=0.0):
    """N random pairwise queries: rollouts at two uniform weights, labelled by a BT user (beta=1)."""
    rng = np.random.default_rng(seed)
    model = objectnav_model()
    w = rng.dirichlet(np.ones(5), size=(n, 2))
    r1, r2 = model.sample(w[:, 0], rng), model.sample(w[:, 1], rng)
    user = SimulatedUser(w_star, rationality=1.0, skip_margin=skip_margin, seed=seed)
    return PairwiseComparisons(r1, r2, user.label_pairs(r1, r2), model.objectives)


def test_learner_protocol():
    assert isinstance(PairwiseLearner(), WeightLearner)


@pytest.mark.parametrize("estimator, worst", [("mle", 0.9), ("posterior_mean", 0.88)])
def test_recovers_expert_weights_with_500_comparisons(estimator, worst):
    """Tolerance: cosine >= 0.93 on average over the five scenarios; each >= 0.9 for the MLE,
    >= 0.88 for the posterior mean (which shrinks towards the prior's centre)."""
    sims = []
    for i, sc in enumerate(load_scenarios()):
        est = PairwiseLearner(estimator=estimator).fit(make_data(sc.expert_weights, 500, seed=i))
        assert est.weights.shape == (5,) and est.weights.sum() == pytest.approx(1.0)
        sims.append(cosine_similarity(est.weights, sc.expert_weights))
    assert min(sims) >= worst, sims
    assert np.mean(sims) >= 0.93, sims


def test_more_data_helps():
    w_star = load_scenarios()[4].expert_weights  # quiet operation
    few = [cosine_similarity(PairwiseLearner().fit(make_data(w_star, 10, s)).weights, w_star) for s in range(5)]
    many = [cosine_similarity(PairwiseLearner().fit(make_data(w_star, 300, s)).weights, w_star) for s in range(5)]
    assert np.mean(many) > np.mean(few) + 0.05


def test_separable_labels_push_the_mle_to_a_vertex_but_not_the_posterior_mean():
    # few, noise-free labels all explained by the first objective: the MLE is the vertex e_1
    # (GGI = 0.8, as every pairwise row of the paper's Table 3); the posterior mean stays inside.
    rng = np.random.default_rng(0)
    r1, r2 = rng.normal(size=(8, 5)), rng.normal(size=(8, 5))
    r1[:, 0], r2[:, 0] = 3.0, -3.0
    data = PairwiseComparisons(r1, r2, np.ones(8, dtype=int))
    mle = PairwiseLearner(estimator="mle").fit(data)
    np.testing.assert_allclose(mle.weights, [1, 0, 0, 0, 0], atol=1e-6)
    assert gini_index(mle.weights) == pytest.approx(0.8, abs=1e-6)
    post = PairwiseLearner().fit(data)  # the default: the posterior mean
    assert post.method == "posterior_mean" and np.argmax(post.weights) == 0
    assert np.all(post.weights > 0.005) and gini_index(post.weights) < 0.75
    assert post.std is not None and post.covariance.shape == (5, 5) and post.samples.shape[1] == 5


def test_skipped_queries_are_ignored():
    w_star = load_scenarios()[0].expert_weights
    data = make_data(w_star, 200, seed=3, skip_margin=0.3)
    assert 0 < np.sum(data.labels == SKIP) < 200
    est = PairwiseLearner().fit(data)
    assert est.num_skipped == np.sum(data.labels == SKIP)
    keep = data.labels != SKIP
    est2 = PairwiseLearner().fit(
        PairwiseComparisons(data.sub_rewards_first[keep], data.sub_rewards_second[keep], data.labels[keep])
    )
    np.testing.assert_allclose(est.weights, est2.weights, atol=1e-6)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="empty dataset"):
        PairwiseLearner().fit(PairwiseComparisons.empty(5))
    with pytest.raises(ValueError, match="skipped"):
        PairwiseLearner().fit(PairwiseComparisons(np.zeros((2, 3)), np.ones((2, 3)), [SKIP, SKIP]))
    with pytest.raises(ValueError, match="non-finite"):
        PairwiseComparisons(np.array([[0.0, np.nan]]), np.zeros((1, 2)), [1])
    with pytest.raises(ValueError, match="K=3 objectives but K=5"):
        PairwiseComparisons(np.zeros((2, 3)), np.zeros((2, 3)), [1, 0], objectives=objectnav_model().objectives)
    with pytest.raises(ValueError, match="K=4 objectives but K=3"):
        PairwiseComparisons(np.zeros((2, 3)), np.zeros((2, 4)), [1, 0])
    with pytest.raises(ValueError, match="differ in shape"):
        PairwiseComparisons(np.zeros((2, 3)), np.zeros((3, 3)), [1, 0])
    with pytest.raises(ValueError, match="one per query"):
        PairwiseComparisons(np.zeros((2, 3)), np.zeros((2, 3)), [1])
    with pytest.raises(ValueError, match="-1 \\(skip\\)"):
        PairwiseComparisons(np.zeros((2, 3)), np.zeros((2, 3)), [1, 2])
    with pytest.raises(TypeError, match="PairwiseComparisons"):
        PairwiseLearner().fit([1, 2, 3])
    with pytest.raises(ValueError, match="estimator"):
        PairwiseLearner(estimator="map")


def test_query_generator():
    gen = PairwiseQueryGenerator(5, seed=0)
    w1, w2 = gen.propose()
    assert w1.shape == (5,) and w1.sum() == pytest.approx(1) and not np.allclose(w1, w2)
    assert gen.candidate_weights(7).shape == (7, 5)


def test_mle_is_the_maximum_of_the_likelihood():
    from pbrl.preferences.bradley_terry import pairwise_log_likelihood, signed_pairwise_differences

    data = make_data(load_scenarios()[1].expert_weights, 60, seed=5)
    est = PairwiseLearner(estimator="mle").fit(data)
    others = pairwise_log_likelihood(
        np.random.default_rng(0).dirichlet(np.ones(5), 2000), signed_pairwise_differences(data)
    ).numpy()
    assert est.log_likelihood >= others.max() - 1e-6
