"""Maximum-likelihood estimation on Δ_K ∩ C (the paper's max_{w∈Δ_K} E[log P(y | …; w)]).

The log-likelihood is given as a torch function of one weight vector (gradients by autograd);
the constrained problem max ℓ(w) s.t. w ≥ 0, Σw = 1, aᵢᵀw ≥ bᵢ is solved by SciPy's SLSQP,
which handles the linear constraints exactly (so a solution on a face or vertex of the simplex
is reached exactly, unlike a softmax parameterisation). Several starts – the uniform vector or
the Chebyshev centre of the feasible set, plus random feasible points – guard against the
non-concave group likelihood; the best feasible optimum is returned.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from scipy.optimize import minimize

from pbrl.modules.simplex import project_to_simplex, uniform_weights
from pbrl.preferences.constraints import ConstraintSet


def maximize_on_simplex(
    log_likelihood: Callable[[torch.Tensor], torch.Tensor],
    num_objectives: int,
    *,
    constraints: ConstraintSet | None = None,
    num_starts: int = 3,
    rng: np.random.Generator | int | None = None,
    tol: float = 1e-10,
    max_iter: int = 500,
) -> tuple[np.ndarray, float]:
    """Return (w_hat, ℓ(w_hat)) maximising ``log_likelihood`` over Δ_K ∩ ``constraints``.

    ``log_likelihood`` takes a (1, K) float64 tensor and returns a (1,) tensor.
    """
    rng = np.random.default_rng(rng)
    k = num_objectives
    constrained = constraints is not None and len(constraints) > 0

    def fun(w):
        t = torch.tensor(w, dtype=torch.float64, requires_grad=True)
        val = -log_likelihood(t.unsqueeze(0))[0]
        val.backward()
        grad = t.grad.numpy().copy()
        if not (np.isfinite(val.item()) and np.all(np.isfinite(grad))):
            raise FloatingPointError(f"the log-likelihood or its gradient is not finite at w = {w.tolist()}")
        return float(val.detach()), grad

    cons = [{"type": "eq", "fun": lambda w: np.sum(w) - 1.0, "jac": lambda w: np.ones_like(w)}]
    if constrained:
        g, h = constraints.matrix(include_simplex=False)
        cons.append({"type": "ineq", "fun": lambda w: g @ w - h, "jac": lambda w: g})
        cc = constraints.chebyshev_center()
        if cc is None:
            raise ValueError("the constraint set is empty: no weight vector satisfies all constraints")
        starts = [cc[0]]
        if num_starts > 1:
            starts += list(constraints.sample_uniform(num_starts - 1, rng))
    else:
        starts = [uniform_weights(k)] + list(rng.dirichlet(np.ones(k), size=max(num_starts - 1, 0)))

    best_w, best_f = None, np.inf
    for w0 in starts:
        res = minimize(
            fun,
            w0,
            jac=True,
            method="SLSQP",
            bounds=[(0.0, 1.0)] * k,
            constraints=cons,
            options={"ftol": tol, "maxiter": max_iter},
        )
        w = project_to_simplex(res.x)
        if constrained and not constraints.contains(w, tol=1e-6):
            continue
        f = fun(w)[0]
        if f < best_f:
            best_w, best_f = w, f
    if best_w is None:  # every run ended infeasible: fall back to the interior start
        best_w = project_to_simplex(starts[0])
        best_f = fun(best_w)[0]
    return best_w, -best_f
