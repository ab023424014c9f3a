import numpy as np
import pytest

from pbrl.preferences.constraints import ConstraintSet, HalfSpace
from pbrl.preferences.posterior import sample_posterior


def test_no_data_returns_the_dirichlet_prior():
    post = sample_posterior(lambda w: np.zeros(len(w)), 4, prior_concentration=[4, 2, 1, 1], num_particles=4000, rng=0)
    np.testing.assert_allclose(post.mean, [0.5, 0.25, 0.125, 0.125], atol=0.015)


def test_conjugate_likelihood_gives_the_dirichlet_posterior():
    # L(w) = prod w_k^c_k with a Dirichlet(1) prior -> Dirichlet(1 + c) posterior
    c = np.array([30.0, 10.0, 5.0, 0.0])
    post = sample_posterior(lambda w: np.log(np.clip(w, 1e-300, None)) @ c, 4, num_particles=3000, rng=1)
    a = 1 + c
    mean = a / a.sum()
    std = np.sqrt(a * (a.sum() - a) / (a.sum() ** 2 * (a.sum() + 1)))
    np.testing.assert_allclose(post.mean, mean, atol=0.01)
    np.testing.assert_allclose(post.std, std, rtol=0.15)
    assert post.num_stages > 1


def test_constraints_truncate_the_posterior():
    cs = ConstraintSet(3, [HalfSpace(np.array([1.0, -1.0, 0.0]), 0.0)])  # w1 >= w2
    post = sample_posterior(lambda w: np.zeros(len(w)), 3, constraints=cs, num_particles=3000, rng=2)
    assert np.all(post.samples[:, 0] >= post.samples[:, 1] - 1e-9)
    # uniform on {w1 >= w2}: E[w3] = 1/3 by symmetry, E[w1] = 1/3 + 1/6 = 1/2 (mirror argument)
    ref = np.random.default_rng(0).dirichlet(np.ones(3), 200000)
    ref = ref[ref[:, 0] >= ref[:, 1]]
    np.testing.assert_allclose(post.mean, ref.mean(0), atol=0.02)


def test_empty_constraint_set_is_an_error():
    cs = ConstraintSet(2, [HalfSpace(np.array([1.0, 0.0]), 0.8), HalfSpace(np.array([-1.0, 0.0]), -0.2)])
    with pytest.raises(ValueError, match="empty"):
        sample_posterior(lambda w: np.zeros(len(w)), 2, constraints=cs, rng=0)
