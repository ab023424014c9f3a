"""Half-space constraints on Δ_K: the constraint buffer C of Algorithm 1 (Supplementary A).

Each accepted group comparison removes the weights of the rejected group, i.e. adds a half-space
aᵀw ≥ b. The feasible set Δ_K ∩ {aᵢᵀw ≥ bᵢ} is a convex polytope; this module tests membership
and feasibility (a linear programme), finds an interior point (its Chebyshev centre inside the
simplex's affine hull) and samples it uniformly by hit-and-run, which the query generator and the
posterior sampler need once the feasible set is too small for rejection sampling from Δ_K.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog


@dataclass(frozen=True)
class HalfSpace:
    """The half-space {w : aᵀw ≥ b}."""

    a: np.ndarray
    b: float

    def __post_init__(self):
        a = np.asarray(self.a, dtype=np.float64)
        if a.ndim != 1 or not np.all(np.isfinite(a)) or not np.isfinite(self.b):
            raise ValueError("a half-space needs a finite 1-D normal a and a finite offset b")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", float(self.b))


@dataclass
class ConstraintSet:
    """Δ_K intersected with a list of half-spaces aᵢᵀw ≥ bᵢ."""

    num_objectives: int
    halfspaces: list[HalfSpace] = field(default_factory=list)

    # ---- representation -------------------------------------------------------------------
    def matrix(self, include_simplex: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(G, h) with the feasible set = {w : Gw ≥ h, 1ᵀw = 1}; rows w_k ≥ 0 included."""
        k = self.num_objectives
        rows = [np.eye(k)] if include_simplex else []
        offs = [np.zeros(k)] if include_simplex else []
        if self.halfspaces:
            rows.append(np.stack([hs.a for hs in self.halfspaces]))
            offs.append(np.array([hs.b for hs in self.halfspaces]))
        if not rows:
            return np.zeros((0, k)), np.zeros(0)
        return np.concatenate(rows), np.concatenate(offs)

    def __len__(self) -> int:
        return len(self.halfspaces)

    def with_halfspace(self, hs: HalfSpace) -> ConstraintSet:
        if hs.a.shape[0] != self.num_objectives:
            raise ValueError(f"half-space normal has {hs.a.shape[0]} entries, expected K={self.num_objectives}")
        return ConstraintSet(self.num_objectives, [*self.halfspaces, hs])

    # ---- queries --------------------------------------------------------------------------
    def contains(self, w, tol: float = 1e-9) -> np.ndarray:
        """Boolean mask: which rows of ``w`` (shape (..., K)) satisfy every half-space."""
        w = np.asarray(w, dtype=np.float64)
        if not self.halfspaces:
            return np.ones(w.shape[:-1], dtype=bool)
        g, h = self.matrix(include_simplex=False)
        return np.all(w @ g.T >= h - tol, axis=-1)

    def chebyshev_center(self) -> tuple[np.ndarray, float] | None:
        """Centre and radius of the largest ball (within the simplex's affine hull) inside the set.

        Returns None when the set is empty. A radius of 0 means the set has no interior.
        """
        k = self.num_objectives
        g, h = self.matrix()
        # distance to a face measured inside the hyperplane 1ᵀw = 1: project the normals
        g_proj = g - g.mean(axis=1, keepdims=True)
        norms = np.linalg.norm(g_proj, axis=1)
        # variables (w, r): maximise r s.t. g·w − r·|P g| ≥ h, Σw = 1, r ≥ 0
        c = np.zeros(k + 1)
        c[-1] = -1.0
        a_ub = np.hstack([-g, norms[:, None]])
        b_ub = -h
        a_eq = np.hstack([np.ones((1, k)), np.zeros((1, 1))])
        res = linprog(
            c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[1.0], bounds=[(None, None)] * k + [(0, None)], method="highs"
        )
        if res.status != 0:
            return None
        return res.x[:k], float(res.x[-1])

    def is_feasible(self, min_radius: float = 1e-9) -> bool:
        """True when the set has an interior point (a ball of ``min_radius`` fits inside)."""
        cc = self.chebyshev_center()
        return cc is not None and cc[1] > min_radius

    def sample_uniform(
        self,
        n: int,
        rng: np.random.Generator | int | None = None,
        *,
        burn_in: int | None = None,
        start: np.ndarray | None = None,
    ) -> np.ndarray:
        """``n`` approximately uniform points of the set, by hit-and-run (n independent chains).

        Without half-spaces this is exact: Dirichlet(1) is uniform on Δ_K. With half-spaces the
        chains start at the Chebyshev centre (or ``start``, which must be interior) and take
        ``burn_in`` steps (default 40·K) of hit-and-run: a random direction d with 1ᵀd = 0 and a
        step length uniform on the chord of the polytope along d.
        """
        rng = np.random.default_rng(rng)
        k = self.num_objectives
        if not self.halfspaces:
            return rng.dirichlet(np.ones(k), size=n)
        if start is None:
            cc = self.chebyshev_center()
            if cc is None or cc[1] <= 0:
                raise ValueError("the constraint set is empty: no weight vector satisfies all half-spaces")
            start = cc[0]
        g, h = self.matrix()
        x = np.tile(np.asarray(start, dtype=np.float64), (n, 1))
        steps = burn_in if burn_in is not None else 40 * k
        for _ in range(steps):
            d = rng.standard_normal((n, k))
            d -= d.mean(axis=1, keepdims=True)
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            gd = d @ g.T  # (n, rows)
            slack = x @ g.T - h  # ≥ 0 inside
            with np.errstate(divide="ignore", invalid="ignore"):
                t = -slack / gd
            lo = np.where(gd > 1e-12, t, -np.inf).max(axis=1)
            hi = np.where(gd < -1e-12, t, np.inf).min(axis=1)
            lo = np.minimum(lo, 0.0)
            hi = np.maximum(hi, 0.0)
            x = x + rng.uniform(lo, hi)[:, None] * d
        x = np.clip(x, 0.0, None)
        return x / x.sum(axis=1, keepdims=True)
