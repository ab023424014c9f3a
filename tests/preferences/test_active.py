import numpy as np
import pytest

from pbrl.preferences.active import (
    group_information,
    pairwise_information,
    select_group_query,
    select_group_split,
    select_pairwise_query,
)
from pbrl.preferences.metrics import cosine_similarity
from pbrl.preferences.pairwise import PairwiseLearner
from pbrl.preferences.scenarios import load_scenarios
from pbrl.preferences.sessions import run_pairwise_session
from pbrl.preferences.simulated_users import SimulatedUser
from pbrl.preferences.synthetic import objectnav_model


def two_clusters(n=400):
    rng = np.random.default_rng(0)
    a = rng.dirichlet([40, 5, 5], n // 2)  # near e1
    b = rng.dirichlet([5, 40, 5], n // 2)  # near e2
    return np.vstack([a, b])


def test_bald_prefers_the_pair_that_separates_the_hypotheses():
    samples = two_clusters()
    candidates = np.array(
        [
            [4.0, 0.0, 0.0],  # good for cluster a
            [0.0, 4.0, 0.0],  # good for cluster b
            [0.0, 0.0, 4.0],  # bad for both
            [0.0, 0.0, 4.01],
        ]
    )
    i, j, score = select_pairwise_query(samples, candidates)
    assert {i, j} == {0, 1} and score > 0.3
    # identical trajectories carry no information
    assert pairwise_information(samples, candidates[2:3], candidates[2:3])[0] == pytest.approx(0.0, abs=1e-9)


def test_group_information_and_split():
    samples = two_clusters()
    g_sep = (np.tile([4.0, 0, 0], (1, 3, 1)), np.tile([0, 4.0, 0], (1, 3, 1)))
    g_none = (np.tile([0, 0, 4.0], (1, 3, 1)), np.tile([0, 0, 4.0], (1, 3, 1)))
    c1 = np.concatenate([g_none[0], g_sep[0]])
    c2 = np.concatenate([g_none[1], g_sep[1]])
    best, score = select_group_query(samples, c1, c2)
    assert best == 1 and score > 0.3
    assert group_information(samples, *g_none)[0] == pytest.approx(0.0, abs=1e-9)
    u, t, _ = select_group_split(samples, gap=0.1, rng=0)
    proj = samples @ u
    # the chosen split separates the two clusters
    assert abs(np.mean(proj[:200] > t) - np.mean(proj[200:] > t)) > 0.9


def test_active_pairwise_session_learns():
    model = objectnav_model()
    sc = load_scenarios()[0]
    rng = np.random.default_rng(0)
    user = SimulatedUser(sc.expert_weights, seed=0)
    res = run_pairwise_session(
        PairwiseLearner(estimator="posterior_mean", num_particles=1000),
        lambda w: model.sample(w, rng),
        user,
        60,
        checkpoints=[10, 60],
        active=True,
        seed=0,
        objectives=model.objectives,
    )
    assert set(res.estimates) == {10, 60} and len(res.data) == 60
    assert cosine_similarity(res.estimates[60].weights, sc.expert_weights) > 0.85
    assert res.estimates[60].std.sum() < res.estimates[10].std.sum()
