"""Group trajectory comparison (paper Sec. 3.3 and Supplementary A, Algorithm 1).

Each query shows the user two groups of M trajectories rolled out at weights from two regions of
Δ_K on either side of a hyperplane, G1 = {uᵀw ≥ t + gap/2} and G2 = {uᵀw ≤ t − gap/2}; the user
gives one label for the group pair. Algorithm 1 as implemented here:

1. :class:`GroupQueryGenerator` draws the split (a random direction u in the simplex's tangent
   space through a random point of the still-feasible set, or one chosen from the posterior) and
   M weights uniformly from each group inside the feasible set; the caller rolls the policy out
   once per weight (trajectory j of group 1 is paired with trajectory j of group 2).
2. The label is stored with the rollouts' sub-rewards (:class:`GroupComparisons`).
3. The constraint. Algorithm 1 factorises the groups' reward differences as
   R₂ − R₁ = (a − (b + ½)1) cᵀ; with the constant c of Supplementary A's construction every
   pair has the same difference, whose least-squares fit is the mean d̄ = (1/M)Σ_j (r(τ¹_j) − r(τ²_j)).
   Every pair's Bradley–Terry logit at weights w is then β wᵀd̄, and Theorem 1 says: if each
   pair favours group 2 by a logit of at least κ = c(b₁ − b₂)/2 = 0.7, group 1 wins ≥ αM pairs
   with probability ≤ δ once M satisfies the bound. So a label "group 1 preferred" removes
   {w : β wᵀd̄ ≤ −κ} (keeps the half-space β d̄ᵀw ≥ −κ), and "group 2 preferred" removes
   {w : β wᵀd̄ ≥ κ} – but only when :func:`guarantee_holds` (M, α, δ). A constraint that would
   empty the feasible set (contradicting earlier labels) is not added and is reported. Pairs
   with unequal differences make the guarantee approximate: the mean is the rank-one fit.
4. The estimate: by default – beyond the paper – the posterior mean (and std) on Δ_K ∩ C under
   the α-rule likelihood of :mod:`pbrl.preferences.bradley_terry` with informative skips (a
   skipped query says the groups' pairs disagree, so it tells about w too; at M = 2 about half
   the queries are skipped); ``estimator="mle"`` is the paper's constrained MLE
   max_{w ∈ Δ_K ∩ C} Σ_n log P(y_n | G¹_n, G²_n; w) over the labelled queries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pbrl.preferences.active import select_group_split
from pbrl.preferences.bradley_terry import GROUP_LIKELIHOODS, group_log_likelihood, required_count
from pbrl.preferences.comparisons import PREFER_FIRST, PREFER_SECOND, SKIP, GroupComparisons, GroupQuery
from pbrl.preferences.constraints import ConstraintSet, HalfSpace
from pbrl.preferences.estimate import WeightEstimate
from pbrl.preferences.group_guarantee import PAPER_GAP, PAPER_MARGIN, group_size_bound, guarantee_holds
from pbrl.preferences.pairwise import _check_estimator
from pbrl.preferences.posterior import sample_posterior
from pbrl.preferences.simplex_mle import maximize_on_simplex


def group_constraint(
    sub_rewards_first, sub_rewards_second, label: int, *, rationality: float = 1.0, margin: float = PAPER_MARGIN
) -> HalfSpace:
    """The half-space a trusted group label keeps (step 3 of the module docstring).

    ``sub_rewards_*`` are the two groups' (M, K) rollouts, paired by row. Group 1 preferred:
    keep β d̄ᵀw ≥ −κ; group 2 preferred: keep −β d̄ᵀw ≥ −κ; d̄ the mean pair difference, κ = margin.
    """
    d = np.mean(
        np.asarray(sub_rewards_first, dtype=np.float64) - np.asarray(sub_rewards_second, dtype=np.float64), axis=0
    )
    if label == PREFER_FIRST:
        return HalfSpace(rationality * d, -margin)
    if label == PREFER_SECOND:
        return HalfSpace(-rationality * d, -margin)
    raise ValueError("a skipped group query adds no constraint")


@dataclass(frozen=True)
class ConstraintReport:
    """Which group labels became half-space constraints, and why the others did not."""

    constraints: ConstraintSet
    used: tuple[int, ...]  # query indices whose constraint was added
    conflicting: tuple[int, ...]  # labels whose constraint would have emptied Δ_K ∩ C
    guarantee: bool  # Theorem 1 holds for (M, α, δ)
    group_size_bound: float


class GroupComparisonLearner:
    """Reward-weight learner from group comparisons (Algorithm 1 + Theorem 1).

    ``alpha`` is the group-preference threshold, ``delta`` the error level of Theorem 1 (paper's
    example: α = 2/3, δ = 0.05 ⇒ constraints from M ≥ 5; smaller M: likelihood only).
    ``likelihood`` ∈ {"alpha_rule", "pairs"}; ``informative_skips`` adds the skipped queries to
    the α-rule likelihood (beyond the paper, which drops them); ``estimator`` ∈ {"mle",
    "posterior_mean"}; ``use_constraints=False`` gives the unconstrained MLE (an ablation);
    ``margin`` is κ of the constraint (Theorem 1's c(b₁ − b₂)/2).

    Defaults: the posterior mean (with its std) of the α-rule likelihood with informative skips –
    the best of the variants on the benchmark (``benchmarks/RESULTS.md``). ``informative_skips=None``
    means: on for the posterior mean with the α-rule, off for ``estimator="mle"`` (the paper's
    estimator, which drops skipped queries) and for the ``pairs`` likelihood.
    """

    def __init__(
        self,
        *,
        alpha: float = 2 / 3,
        delta: float = 0.05,
        rationality: float = 1.0,
        likelihood: str = "alpha_rule",
        informative_skips: bool | None = None,
        estimator: str = "posterior_mean",
        use_constraints: bool = True,
        margin: float = PAPER_MARGIN,
        prior_concentration=1.0,
        num_particles: int = 2000,
        with_posterior: bool = False,
        num_starts: int = 3,
        seed: int | None = 0,
    ):
        required_count(2, alpha)  # validates α
        group_size_bound(alpha, delta)  # validates δ
        if likelihood not in GROUP_LIKELIHOODS:
            raise ValueError(f"unknown group likelihood {likelihood!r}; choose one of {GROUP_LIKELIHOODS}")
        if informative_skips is None:
            informative_skips = estimator == "posterior_mean" and likelihood == "alpha_rule"
        if informative_skips and likelihood != "alpha_rule":
            raise ValueError("informative skips need the 'alpha_rule' group likelihood")
        if not np.isfinite(rationality) or rationality <= 0:
            raise ValueError(f"rationality β must be positive and finite, got {rationality}")
        if not margin > 0:
            raise ValueError(f"the constraint margin κ must be positive, got {margin}")
        self.alpha = alpha
        self.delta = delta
        self.rationality = float(rationality)
        self.likelihood = likelihood
        self.informative_skips = bool(informative_skips)
        self.estimator = _check_estimator(estimator)
        self.use_constraints = use_constraints
        self.margin = margin
        self.prior_concentration = prior_concentration
        self.num_particles = num_particles
        self.with_posterior = with_posterior
        self.num_starts = num_starts
        self.seed = seed

    def log_likelihood(self, data: GroupComparisons):
        """w (S, K) ↦ Σ_n log P(y_n | …; w) as a torch tensor (S,), with this learner's settings."""
        kw = dict(
            alpha=self.alpha,
            rationality=self.rationality,
            likelihood=self.likelihood,
            informative_skips=self.informative_skips,
        )
        return lambda w: group_log_likelihood(w, data, **kw)

    def constraint_report(self, data: GroupComparisons) -> ConstraintReport:
        """Build the constraint buffer C of Algorithm 1 from the labelled, trusted queries."""
        k = data.num_objectives
        bound = group_size_bound(self.alpha, self.delta)
        trusted = data.group_size >= 1 and guarantee_holds(data.group_size, self.alpha, self.delta)
        cset = ConstraintSet(k)
        used, conflicting = [], []
        if self.use_constraints and trusted:
            for n, y in enumerate(data.labels):
                if y == SKIP:
                    continue
                hs = group_constraint(
                    data.sub_rewards_first[n],
                    data.sub_rewards_second[n],
                    int(y),
                    rationality=self.rationality,
                    margin=self.margin,
                )
                candidate = cset.with_halfspace(hs)
                if candidate.is_feasible(min_radius=1e-6):
                    cset = candidate
                    used.append(n)
                else:
                    conflicting.append(n)
        return ConstraintReport(cset, tuple(used), tuple(conflicting), trusted, bound)

    def fit(self, data: GroupComparisons) -> WeightEstimate:
        if not isinstance(data, GroupComparisons):
            raise TypeError(f"GroupComparisonLearner.fit expects GroupComparisons, got {type(data).__name__}")
        if len(data) == 0:
            raise ValueError("empty dataset: group weight inference needs at least one group comparison")
        if data.num_labelled == 0 and not self.informative_skips:
            raise ValueError(f"all {len(data)} group queries were skipped: no label to learn from")
        k = data.num_objectives
        rng = np.random.default_rng(self.seed)
        report = self.constraint_report(data)
        ll_torch = self.log_likelihood(data)

        def ll_numpy(w):
            return ll_torch(w).numpy()

        cons = report.constraints if len(report.constraints) else None
        post = None
        if self.estimator == "posterior_mean" or self.with_posterior:
            post = sample_posterior(
                ll_numpy,
                k,
                prior_concentration=self.prior_concentration,
                constraints=cons,
                num_particles=self.num_particles,
                rng=rng,
            )
        if self.estimator == "mle":
            w, ll = maximize_on_simplex(ll_torch, k, constraints=cons, num_starts=self.num_starts, rng=rng)
        else:
            w = post.mean
            ll = float(ll_numpy(w)[0])
        info = {
            "constraints": report.constraints,
            "used_queries": report.used,
            "conflicting_queries": report.conflicting,
            "guarantee_holds": report.guarantee,
            "group_size_bound": report.group_size_bound,
            "alpha": self.alpha,
            "delta": self.delta,
        }
        if post is not None:
            info.update(smc_stages=post.num_stages, mh_acceptance=post.acceptance_rate)
        return WeightEstimate(
            weights=w,
            method=self.estimator,
            log_likelihood=ll,
            std=None if post is None else post.std,
            covariance=None if post is None else post.covariance,
            samples=None if post is None else post.samples,
            num_queries=len(data),
            num_skipped=len(data) - data.num_labelled,
            objectives=data.objectives,
            info=info,
        )


class GroupQueryGenerator:
    """Draws the two weight groups of the next group comparison (Algorithm 1, first lines).

    ``gap`` is the Euclidean width of the band left between the groups inside Δ_K. Pass the
    current constraint set (``learner.constraint_report(data).constraints``) so that both groups
    are drawn from the still-feasible weights. ``propose(..., posterior_samples=S, active=True)``
    splits along the posterior's most promising axis
    (:func:`pbrl.preferences.active.select_group_split`) instead of a random direction.
    The returned :class:`GroupQuery` stores the split as aᵀw = b with a = u · 0.5/gap, so that
    b_high − b_low = 0.5, Supplementary A's normalisation b₁ − b₂ = 0.5.
    """

    def __init__(
        self, num_objectives: int, group_size: int, *, gap: float = 0.1, seed: int | None = None, max_tries: int = 200
    ):
        if num_objectives < 2:
            raise ValueError("group queries need K ≥ 2 objectives")
        if group_size < 1:
            raise ValueError(f"the group size M must be ≥ 1, got {group_size}")
        if not 0 < gap < 1:
            raise ValueError(f"gap must lie in (0, 1), got {gap}")
        self.num_objectives = num_objectives
        self.group_size = group_size
        self.gap = gap
        self.max_tries = max_tries
        self.rng = np.random.default_rng(seed)

    def _random_direction(self) -> np.ndarray:
        u = self.rng.standard_normal(self.num_objectives)
        u -= u.mean()
        return u / np.linalg.norm(u)

    def _build(self, u: np.ndarray, t: float, feasible: ConstraintSet) -> GroupQuery | None:
        half = self.gap / 2
        g1 = feasible.with_halfspace(HalfSpace(u, t + half))
        g2 = feasible.with_halfspace(HalfSpace(-u, -(t - half)))
        c1, c2 = g1.chebyshev_center(), g2.chebyshev_center()
        if c1 is None or c2 is None or c1[1] <= 1e-6 or c2[1] <= 1e-6:
            return None
        w1 = g1.sample_uniform(self.group_size, self.rng, start=c1[0])
        w2 = g2.sample_uniform(self.group_size, self.rng, start=c2[0])
        scale = PAPER_GAP / self.gap
        return GroupQuery(
            normal=u * scale, b_high=(t + half) * scale, b_low=(t - half) * scale, weights_first=w1, weights_second=w2
        )

    def propose(
        self, constraints: ConstraintSet | None = None, *, posterior_samples=None, active: bool = False
    ) -> GroupQuery:
        feasible = constraints if constraints is not None else ConstraintSet(self.num_objectives)
        if active:
            if posterior_samples is None:
                raise ValueError("active group queries need posterior samples")
            u, t, _ = select_group_split(posterior_samples, self.gap, rng=self.rng)
            q = self._build(u, t, feasible)
            if q is not None:
                return q
        for _ in range(self.max_tries):
            u = self._random_direction()
            centre = feasible.sample_uniform(1, self.rng)[0]
            q = self._build(u, float(u @ centre), feasible)
            if q is not None:
                return q
        raise RuntimeError(
            f"could not split the feasible weights into two groups {self.gap} apart "
            f"after {self.max_tries} tries; the feasible set is too small – lower gap"
        )
