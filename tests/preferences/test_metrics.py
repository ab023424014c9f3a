import numpy as np
import pytest

from pbrl.preferences.metrics import cosine_similarity, ggi, gini_index, scenario_judgements, win_rate


def test_gini_one_hot_five_is_point_eight_and_uniform_is_zero():
    assert gini_index([0, 0, 1, 0, 0]) == pytest.approx(0.8)
    assert gini_index(np.full(5, 0.2)) == pytest.approx(0.0, abs=1e-12)
    assert ggi is gini_index


def test_gini_hand_examples():
    # K = 3 one-hot: (K-1)/K
    assert gini_index([1, 0, 0]) == pytest.approx(2 / 3)
    # [.5,.5,0,0,0]: sum_ij |wi-wj| = 2 * (2*3) * 0.5 = 6; / (2 K^2 mu) = 6 / (2*25*0.2) = 0.6
    assert gini_index([0.5, 0.5, 0, 0, 0]) == pytest.approx(0.6)
    # the paper's ICL answer [0.1,0.1,0.1,0.1,0.6]: sum_ij = 2*4*0.5 = 4 -> 0.4
    assert gini_index([0.1, 0.1, 0.1, 0.1, 0.6]) == pytest.approx(0.4)
    # scale invariance and batch
    np.testing.assert_allclose(gini_index(np.array([[2, 0, 0, 0, 0], [1, 1, 1, 1, 1]])), [0.8, 0.0], atol=1e-12)


def test_gini_equals_mean_absolute_difference_form():
    rng = np.random.default_rng(0)
    for w in rng.dirichlet(np.ones(5), size=20):
        mad = np.abs(w[:, None] - w[None, :]).sum() / (2 * 25 * w.mean())
        assert gini_index(w) == pytest.approx(mad)


def test_cosine_similarity_hand_examples():
    assert cosine_similarity([1, 0, 0], [0, 1, 0]) == pytest.approx(0.0)
    assert cosine_similarity([0.2, 0.2], [0.7, 0.7]) == pytest.approx(1.0)
    assert cosine_similarity([1, 0], [1, 1]) == pytest.approx(1 / np.sqrt(2))
    with pytest.raises(ValueError, match="K="):
        cosine_similarity([1, 0, 0], [1, 0])
    with pytest.raises(ValueError, match="non-finite"):
        cosine_similarity([np.nan, 1], [1, 0])
    with pytest.raises(ValueError, match="all-zero"):
        cosine_similarity([0, 0], [1, 0])


def test_win_rate_definition():
    h = np.array([[0, 1, 1], [0, 0, 1], [1, 0, 0]])  # diagonal ignored
    assert win_rate(h) == pytest.approx(4 / 6)
    h2 = h.astype(float)
    np.fill_diagonal(h2, 1.0)
    assert win_rate(h2) == pytest.approx(4 / 6)
    with pytest.raises(ValueError, match="square"):
        win_rate(np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        win_rate(np.array([[0, 2], [0, 0]]))


def test_scenario_judgements_simulated_judge():
    w = np.array([[1.0, 0.0], [0.0, 1.0]])
    r = np.array([[5.0, 0.0], [0.0, 5.0]])  # each trajectory excels where its scenario wants
    h = scenario_judgements(w, r)
    assert win_rate(h) == 1.0
    assert win_rate(scenario_judgements(w, r[::-1])) == 0.0
