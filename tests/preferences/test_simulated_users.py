import numpy as np
import pytest

from pbrl.preferences.comparisons import PREFER_FIRST, PREFER_SECOND, SKIP
from pbrl.preferences.simulated_users import SimulatedUser


def test_pairwise_labels_follow_bradley_terry():
    user = SimulatedUser([0.5, 0.5, 0.0], rationality=2.0, seed=0)
    r1 = np.tile([1.0, 0.0, 0.0], (20000, 1))
    r2 = np.zeros((20000, 3))
    p = 1 / (1 + np.exp(-2.0 * 0.5))
    assert user.preference_probability(r1[0], r2[0]) == pytest.approx(p)
    y = user.label_pairs(r1, r2)
    assert set(np.unique(y)) <= {PREFER_FIRST, PREFER_SECOND}
    assert np.mean(y == PREFER_FIRST) == pytest.approx(p, abs=0.01)


def test_near_ties_are_skipped():
    user = SimulatedUser([1.0, 0.0], skip_margin=0.5, seed=0)
    assert user.label_pair([0.2, 9.0], [0.0, -9.0]) == SKIP  # utility gap 0.2 < 0.5
    assert user.label_pair([3.0, 0.0], [0.0, 0.0]) != SKIP


def test_group_labels_follow_the_alpha_rule():
    rational = SimulatedUser([1.0, 0.0], rationality=1e3, alpha=2 / 3, seed=0)
    good, bad = np.tile([1.0, 0.0], (5, 1)), np.zeros((5, 2))
    assert rational.label_groups(good, bad) == PREFER_FIRST
    assert rational.label_groups(bad, good) == PREFER_SECOND
    mixed_first = np.array([[1.0, 0], [1, 0], [1, 0], [-1, 0], [-1, 0]])  # 3 of 5 wins < 2/3·5
    assert rational.label_groups(mixed_first, bad) == SKIP
    four_of_five = np.array([[1.0, 0], [1, 0], [1, 0], [1, 0], [-1, 0]])
    assert rational.label_groups(four_of_five, bad) == PREFER_FIRST


def test_group_label_rate_matches_binomial_tail():
    user = SimulatedUser([1.0, 0.0], rationality=1.0, seed=1)
    g1, g2 = np.tile([0.5, 0.0], (2, 1)), np.zeros((2, 2))
    p = 1 / (1 + np.exp(-0.5))
    labels = np.array([user.label_groups(g1, g2) for _ in range(6000)])
    assert np.mean(labels == PREFER_FIRST) == pytest.approx(p**2, abs=0.02)  # both pairs won
    assert np.mean(labels == PREFER_SECOND) == pytest.approx((1 - p) ** 2, abs=0.02)


def test_demonstration_hook():
    user = SimulatedUser([0.2, 0.8])
    seen = {}

    def rollout(w):
        seen["w"] = w
        return "trajectory"

    assert user.demonstrate(rollout) == "trajectory"
    np.testing.assert_allclose(seen["w"], [0.2, 0.8])
    with pytest.raises(RuntimeError, match="DemonstrationHook"):
        user.demonstrate(None)


def test_bad_inputs():
    with pytest.raises(ValueError, match="sum to 1"):
        SimulatedUser([0.5, 0.6])
    with pytest.raises(ValueError, match="rationality"):
        SimulatedUser([0.5, 0.5], rationality=0.0)
    user = SimulatedUser([0.5, 0.5])
    with pytest.raises(ValueError, match="K=3"):
        user.label_pairs(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        user.label_pair([np.nan, 0.0], [0.0, 0.0])
