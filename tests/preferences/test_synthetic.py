import numpy as np
import pytest

from pbrl.preferences.synthetic import fleenav_model, objectnav_model


@pytest.mark.parametrize("make", [objectnav_model, fleenav_model])
def test_prioritising_an_objective_raises_its_return(make):
    model = make()
    k = model.num_objectives
    uniform = np.full(k, 1 / k)
    base = model.expected(uniform)
    for j in range(k):
        peaked = np.full(k, 1.0)
        peaked[j] = 4.0  # the paper's ν = 4 prioritisation
        peaked /= peaked.sum()
        assert model.expected(peaked)[j] > base[j]


def test_uniform_prompt_gives_the_tables_uniform_row():
    np.testing.assert_allclose(objectnav_model().expected(np.full(5, 0.2)), [-1.8, 1.2, 3.4, 2.1, -3.2])


def test_user_prefers_trajectories_prompted_with_its_own_weights():
    model = objectnav_model()
    rng = np.random.default_rng(0)
    for w_star in rng.dirichlet(np.ones(5), size=20):
        others = rng.dirichlet(np.ones(5), size=200)
        assert np.all(model.expected(others) @ w_star <= model.expected(w_star) @ w_star + 1e-12)


def test_sampling_noise_and_validation():
    model = objectnav_model()
    r = model.sample(np.full((5000, 5), 0.2), rng=0)
    np.testing.assert_allclose(r.mean(0), model.expected(np.full(5, 0.2)), atol=0.05)
    assert np.all(r.std(0) > 0.1)
    with pytest.raises(ValueError, match="K=3"):
        model.expected(np.ones(3) / 3)
    with pytest.raises(ValueError, match="non-negative"):
        model.expected([1.2, -0.2, 0, 0, 0])
