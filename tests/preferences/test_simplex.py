import numpy as np
import pytest
from scipy.optimize import minimize

from pbrl.modules.simplex import project_to_simplex, sample_dirichlet, uniform_weights, validate_weights
from pbrl.preferences.constraints import ConstraintSet, HalfSpace


@pytest.mark.parametrize(
    "w, msg",
    [
        ([0.5, np.nan, 0.5], "non-finite"),
        ([0.5, np.inf, 0.5], "non-finite"),
        ([1.2, -0.2, 0.0], "negative"),
        ([0.3, 0.3, 0.3], "sum to 1"),
        ([[0.5, 0.5]], "1-D"),
        ([], "empty"),
    ],
)
def test_validate_weights_names_the_problem(w, msg):
    with pytest.raises(ValueError, match=msg):
        validate_weights(w)


def test_validate_weights_wrong_k_and_ok():
    with pytest.raises(ValueError, match="K=5"):
        validate_weights([0.5, 0.5], 5)
    np.testing.assert_allclose(validate_weights([0.25, 0.75], 2), [0.25, 0.75])


def test_projection_known_cases():
    np.testing.assert_allclose(project_to_simplex([0.3, 0.7]), [0.3, 0.7])
    np.testing.assert_allclose(project_to_simplex([2.0, 0.0]), [1.0, 0.0])
    np.testing.assert_allclose(project_to_simplex([1.0, 1.0, 1.0]), np.full(3, 1 / 3))
    np.testing.assert_allclose(project_to_simplex([0.5, 0.5, -3.0]), [0.5, 0.5, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        project_to_simplex([np.nan, 1.0])


def test_projection_matches_numerical_optimum():
    rng = np.random.default_rng(1)
    for v in rng.normal(size=(10, 5)) * 2:
        p = project_to_simplex(v)
        res = minimize(
            lambda w: np.sum((w - v) ** 2),
            np.full(5, 0.2),
            method="SLSQP",
            bounds=[(0, 1)] * 5,
            constraints=[{"type": "eq", "fun": lambda w: w.sum() - 1}],
            options={"ftol": 1e-14},
        )
        np.testing.assert_allclose(p, res.x, atol=1e-5)
    batch = rng.normal(size=(4, 3))
    np.testing.assert_allclose(project_to_simplex(batch), np.stack([project_to_simplex(b) for b in batch]))


def test_dirichlet_sampling():
    w = sample_dirichlet(5, 4000, rng=0)
    assert w.shape == (4000, 5)
    np.testing.assert_allclose(w.sum(1), 1.0)
    np.testing.assert_allclose(w.mean(0), 0.2, atol=0.01)
    w2 = sample_dirichlet(3, 4000, concentration=[8, 1, 1], rng=0)
    np.testing.assert_allclose(w2.mean(0), [0.8, 0.1, 0.1], atol=0.01)
    assert sample_dirichlet(3, rng=0).shape == (3,)
    with pytest.raises(ValueError, match="positive"):
        sample_dirichlet(3, concentration=0.0)
    np.testing.assert_allclose(uniform_weights(4), 0.25)


def test_constraint_set_sampling_and_feasibility():
    cs = ConstraintSet(3, [HalfSpace(np.array([1.0, 0, 0]), 0.5)])  # w1 >= 0.5
    assert cs.is_feasible()
    x = cs.sample_uniform(3000, rng=0)
    assert np.all(x[:, 0] >= 0.5 - 1e-9) and np.allclose(x.sum(1), 1)
    # uniform on the sub-triangle w1 >= 0.5: mean w1 = 0.5 + 0.5/3
    assert x[:, 0].mean() == pytest.approx(0.5 + 0.5 / 3, abs=0.02)
    empty = cs.with_halfspace(HalfSpace(np.array([-1.0, 0, 0]), -0.4))  # and w1 <= 0.4
    assert not empty.is_feasible()
    with pytest.raises(ValueError, match="empty"):
        empty.sample_uniform(5, rng=0)
    c, r = cs.chebyshev_center()
    assert cs.contains(c) and r > 0


@pytest.mark.parametrize(
    "w, ok",
    [
        ([0.5, 0.5 + 5e-5], True),  # inside SIMPLEX_ATOL: typed weights, float32 rounding
        ([0.3333, 0.3333, 0.3334], True),
        ([0.5, 0.5 + 5e-4], False),  # outside: a real mistake
        ([0.7, 0.2], False),
        ([1.0 + 1e-9, -1e-9], False),  # Δ_K is non-negative, with no tolerance on entries
    ],
)
def test_validate_weights_is_the_policy_check(w, ok):
    """One notion of "on Δ_K": the weight learners' numpy check and the policy/transform's torch check
    accept and reject the same vectors, with the same message."""
    import torch

    from pbrl.modules.simplex import check_reward_weights

    def outcome(fn, x):
        try:
            fn(x)
            return None
        except ValueError as e:
            return str(e)

    a = outcome(lambda x: validate_weights(x, name="w"), w)
    b = outcome(lambda x: check_reward_weights(torch.tensor(x, dtype=torch.float64), name="w"), w)
    assert a == b
    assert (a is None) == ok, a
