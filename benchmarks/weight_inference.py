"""Weight-inference benchmark: the structure of the paper's Table 3 / S3 (and Table 4's win rate).

    .venv/bin/python benchmarks/weight_inference.py            # default, ~2-3 min on 2 cores
    .venv/bin/python benchmarks/weight_inference.py --seeds 5 --particles 4000   # bigger

Simulated users are the five ObjectNav scenarios (pbrl/configs/scenarios/objectnav.yaml; their
expert weights are OURS, the paper does not publish its experts'), each with ``--seeds`` seeds.
Trajectories are NOT rollouts of a trained policy: their summed sub-rewards come from the
synthetic Pareto-support model of pbrl/preferences/synthetic.py (the printed table says so).
Users label by Bradley–Terry with rationality ``--rationality`` (1 = the paper's model); group
labels by Supplementary A's α-rule (α = 2/3; Theorem-1 constraints with δ = 0.05, i.e. M ≥ 5).

For every method, one session per (scenario, seed) runs to the largest N and the estimators are
refitted on its first N queries: pairwise N ∈ {10, 20, 50, 100, 200, 500}; group M = 2,
N ∈ {5, 10, 25}; group M = 5, N ∈ {2, 4, 10}; random and active queries; MLE (the paper) and
posterior mean (ours). Language: the four prompt variants through the offline sentence-embedding
backend (not ChatGPT), on the paper's test instructions. Reported: cosine similarity to the
expert weights and GGI (mean ± std over users), a simulated-judge win rate (Table 4's formula,
judge = each scenario's expert weights scoring one sampled trajectory per prediction), and wall
time per fit. The paper's figures are printed beside ours.

Random-w* users (``--users``, default 50 per α; issue 13): w* ~ Dirichlet(α), α ∈ {0.3, 1.0}, the
same synthetic trajectories and Bradley–Terry users; every estimator and group likelihood
variant on the same sessions: the paper's MLE (skips dropped), the posterior mean with skips
dropped, with the ``pairs`` likelihood, and with informative skips (the default of
``GroupComparisonLearner`` / ``pbrl infer``); random against active (expected-information)
queries; the uniform guess as the floor.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pbrl.preferences.comparisons import GroupComparisons, PairwiseComparisons  # noqa: E402
from pbrl.preferences.group import GroupComparisonLearner  # noqa: E402
from pbrl.preferences.metrics import cosine_similarity, gini_index, scenario_judgements, win_rate  # noqa: E402
from pbrl.preferences.pairwise import PairwiseLearner  # noqa: E402
from pbrl.preferences.scenarios import load_scenarios  # noqa: E402
from pbrl.preferences.sessions import run_group_session, run_pairwise_session  # noqa: E402
from pbrl.preferences.simulated_users import SimulatedUser  # noqa: E402
from pbrl.preferences.synthetic import objectnav_model  # noqa: E402

# Paper, Table S3 (ProcTHOR ObjectNav): (Sim, GGI); Table 4: win rate.
PAPER = {
    ("pairwise", 1, 10): (0.369, 0.800),
    ("pairwise", 1, 20): (0.356, 0.800),
    ("pairwise", 1, 50): (0.358, 0.800),
    ("pairwise", 1, 100): (0.505, 0.800),
    ("pairwise", 1, 200): (0.587, 0.800),
    ("pairwise", 1, 500): (0.897, 0.800),
    ("group", 2, 5): (0.689, 0.626),
    ("group", 2, 10): (0.793, 0.618),
    ("group", 2, 25): (0.935, 0.657),
    ("group", 5, 2): (0.722, 0.634),
    ("group", 5, 4): (0.682, 0.762),
    ("group", 5, 10): (0.862, 0.641),
    ("language", "plain", 1): (0.530, 0.388),
    ("language", "icl", 1): (0.529, 0.379),
    ("language", "cot", 1): (0.614, 0.391),
    ("language", "icl+cot", 1): (0.482, 0.347),
}
PAPER_WIN = {
    ("pairwise", 1, 50): 0.552,
    ("group", 2, 25): 0.650,
    ("group", 5, 10): 0.588,
    ("language", "cot", 1): 0.600,
}
PAIRWISE_N = (10, 20, 50, 100, 200, 500)
GROUP_N = {2: (5, 10, 25), 5: (2, 4, 10)}
SECTION = "## Weight inference (`benchmarks/weight_inference.py`)"


def prefix_pairwise(d: PairwiseComparisons, n: int) -> PairwiseComparisons:
    return PairwiseComparisons(d.sub_rewards_first[:n], d.sub_rewards_second[:n], d.labels[:n], d.objectives)


def prefix_group(d: GroupComparisons, n: int) -> GroupComparisons:
    return GroupComparisons(
        d.sub_rewards_first[:n],
        d.sub_rewards_second[:n],
        d.labels[:n],
        None if d.queries is None else d.queries[:n],
        d.objectives,
    )


class Results:
    """predictions[(method, m, n, queries, estimator)][seed][scenario] = (weights, fit seconds)."""

    def __init__(self):
        self.pred: dict = {}
        self.counts: dict = {}  # (method, m, n, queries) -> list of (labelled, constraints)

    def add(self, key, seed, scenario, weights, seconds):
        self.pred.setdefault(key, {}).setdefault(seed, {})[scenario] = (np.asarray(weights), seconds)

    def summary(self, key, scenarios, model, judge_rng_seed=0):
        per_seed = self.pred[key]
        sims, ggis, secs, wins = [], [], [], []
        for seed, by_sc in per_seed.items():
            preds = []
            for sc in scenarios:
                w, s = by_sc[sc.key]
                sims.append(cosine_similarity(w, sc.expert_weights))
                ggis.append(gini_index(w))
                secs.append(s)
                preds.append(w)
            rng = np.random.default_rng(judge_rng_seed + seed)
            traj = model.sample(np.stack(preds), rng)  # one trajectory per predicted weight vector
            wins.append(win_rate(scenario_judgements(np.stack([sc.expert_weights for sc in scenarios]), traj)))
        return (np.mean(sims), np.std(sims), np.mean(ggis), np.std(ggis), np.mean(wins), 1e3 * np.mean(secs))


RU_SECTION = "## Weight inference, random-w* users only (`benchmarks/weight_inference.py --random-users-only`)"


def run_random_users_only(args) -> str:
    """Only the random-w* protocol (e.g. to compare active-query settings), in its own RESULTS section."""
    torch.set_num_threads(1)
    t = time.perf_counter()
    extra = {LARGE: tuple(args.large_candidates)} if args.large_candidates else {}
    ru = random_users(args, active_candidates={"active": (16, 6), **extra})
    head = [
        RU_SECTION,
        "",
        f"Command: `.venv/bin/python benchmarks/weight_inference.py {' '.join(sys.argv[1:])}`; 2-core x86_64 VM "
        f"shared with other jobs, no GPU, torch {torch.__version__}, 1 thread; {time.perf_counter() - t:.0f} s.",
    ]
    return "\n".join(head + random_users_report(ru, args)) + "\n"


def run(args) -> str:
    torch.set_num_threads(1)
    t_start = time.perf_counter()
    model = objectnav_model()
    scenarios = load_scenarios("objectnav")
    res = Results()
    objectives = model.objectives
    queries = ("random",) if args.no_active else ("random", "active")
    mle = dict(estimator="mle")
    post = dict(estimator="posterior_mean", num_particles=args.particles)

    for seed in range(args.seeds):
        for si, sc in enumerate(scenarios):
            base = 1000 * seed + 10 * si
            for q in queries:
                # ---- pairwise ------------------------------------------------------------------
                rng = np.random.default_rng(base + 1)
                user = SimulatedUser(sc.expert_weights, rationality=args.rationality, seed=base + 2)
                n_max = max(PAIRWISE_N) if q == "random" else args.active_pairwise_max
                sess = run_pairwise_session(
                    PairwiseLearner(**post),
                    lambda w: model.sample(w, rng),
                    user,
                    n_max,
                    active=q == "active",
                    seed=base + 3,
                    objectives=objectives,
                    checkpoints=[n_max],
                )
                for n in PAIRWISE_N:
                    if n > n_max:
                        continue
                    d = prefix_pairwise(sess.data, n)
                    for est, kw in (("mle", mle), ("posterior", post)):
                        if d.num_labelled == 0:
                            continue
                        t = time.perf_counter()
                        w = PairwiseLearner(**kw, seed=seed).fit(d).weights
                        res.add(("pairwise", 1, n, q, est), seed, sc.key, w, time.perf_counter() - t)
                # ---- group ---------------------------------------------------------------------
                for m, ns in GROUP_N.items():
                    rng = np.random.default_rng(base + 4 + m)
                    user = SimulatedUser(sc.expert_weights, rationality=args.rationality, seed=base + 5 + m)
                    learner = GroupComparisonLearner(**post)
                    sess = run_group_session(
                        learner,
                        lambda w: model.sample(w, rng),
                        user,
                        max(ns),
                        m,
                        active=q == "active",
                        seed=base + 6 + m,
                        objectives=objectives,
                        checkpoints=[max(ns)],
                    )
                    for n in ns:
                        d = prefix_group(sess.data, n)
                        n_cons = len(learner.constraint_report(d).constraints) if d.num_labelled else 0
                        res.counts.setdefault(("group", m, n, q), []).append((d.num_labelled, n_cons))
                        for est, kw in (
                            ("mle", mle),
                            ("posterior", {**post, "informative_skips": False}),
                            ("posterior_skips", {**post, "informative_skips": True}),
                        ):
                            t = time.perf_counter()
                            if d.num_labelled == 0 and est != "posterior_skips":  # every query skipped
                                w = np.full(len(objectives), 1 / len(objectives))
                            else:
                                w = GroupComparisonLearner(**kw, seed=seed).fit(d).weights
                            res.add(("group", m, n, q, est), seed, sc.key, w, time.perf_counter() - t)
        print(f"  seed {seed} done ({time.perf_counter() - t_start:.0f} s)", flush=True)

    # ---- language (deterministic: one "seed") ----------------------------------------------------
    lang_ok = not args.no_language
    if lang_ok:
        try:
            from pbrl.preferences.embedding_backend import EmbeddingBackend
            from pbrl.preferences.language import LanguageLearner

            backend = EmbeddingBackend()
            backend.embed(["warm-up"])  # load the model outside the timed fits
            for variant in ("plain", "icl", "cot", "icl+cot"):
                learner = LanguageLearner(backend, variant=variant)
                for sc in scenarios:
                    t = time.perf_counter()
                    w = learner.fit(sc.instruction).weights
                    res.add(("language", variant, 1, "-", "-"), 0, sc.key, w, time.perf_counter() - t)
        except RuntimeError as e:  # offline model not installed
            print(f"  language benchmark skipped: {e}")
            lang_ok = False
    uniform = np.full(len(objectives), 1 / len(objectives))
    for sc in scenarios:
        res.add(("uniform", "-", 0, "-", "-"), 0, sc.key, uniform, 0.0)

    extra = {LARGE: tuple(args.large_candidates)} if getattr(args, "large_candidates", None) else {}
    ru = random_users(args, active_candidates={"active": (16, 6), **extra}) if args.users > 0 else None
    if ru is not None and args.save_raw:
        import json

        args.save_raw.write_text(json.dumps([[list(map(str, k)), list(map(float, v))] for k, v in ru.items()]))
    elapsed = time.perf_counter() - t_start
    return report(res, scenarios, model, args, elapsed, lang_ok, ru)


GROUP_VARIANTS = {  # name -> GroupComparisonLearner keywords (posterior particles added below)
    "MLE (paper)": dict(estimator="mle"),
    "posterior, skips dropped": dict(estimator="posterior_mean", informative_skips=False),
    "posterior, pairs": dict(estimator="posterior_mean", likelihood="pairs"),
    "posterior, informative skips (default)": dict(estimator="posterior_mean", informative_skips=True),
}
RU_PAIRWISE_N = (10, 25, 50)
RU_GROUP_N = {2: (5, 10, 15, 25), 5: (4, 10)}


PAIRWISE_ESTIMATORS = ("MLE (paper)", "posterior mean (default)")
LARGE = "active, larger candidate pools"


def random_users(
    args,
    *,
    rollout_for=None,
    objectives=None,
    pairwise_n=RU_PAIRWISE_N,
    group_n=RU_GROUP_N,
    variants=GROUP_VARIANTS,
    pairwise_estimators=PAIRWISE_ESTIMATORS,
    demonstrate=None,
    progress=None,
    active_candidates=None,
) -> dict:
    """cos(ŵ, w*) for users with w* ~ Dirichlet(α): {(α, method, M, N, queries, variant): [cos per user]}.

    ``rollout_for(seed)`` gives a session's rollout function (default: the synthetic model with its
    own rng; the env benchmark passes its pool of policy episodes), ``objectives`` its K names;
    ``demonstrate(user, seed)`` (optional) returns a demonstration learner's ŵ for a simulated user;
    ``active_candidates``: {query name: (pairwise candidate rollouts, group candidate queries)} per
    active round (default {"active": (16, 6)}, the sessions' defaults), every one on the same users.
    """
    active_candidates = active_candidates or {"active": (16, 6)}
    if rollout_for is None:
        model = objectnav_model()
        objectives = model.objectives

        def rollout_for(seed):
            rng = np.random.default_rng(seed)
            return lambda w: model.sample(w, rng)

    k = len(objectives)
    out: dict = {}
    post = dict(num_particles=args.particles)
    uniform = np.full(k, 1.0 / k)
    default = GROUP_VARIANTS["posterior, informative skips (default)"]
    for ai, conc in enumerate((0.3, 1.0)):
        w_stars = np.random.default_rng(5000 + ai).dirichlet(np.full(k, conc), size=args.users)
        for u, w_star in enumerate(w_stars):
            base = 100_000 * (ai + 1) + 100 * u
            add = lambda key, w: out.setdefault((conc, *key), []).append(cosine_similarity(w, w_star))  # noqa: E731
            add(("uniform", "-", 0, "-", "-"), uniform)
            if demonstrate is not None:
                add(("demonstration", "-", 1, "-", "-"), demonstrate(SimulatedUser(w_star, seed=base + 9), base))
            queries = ("random",) if args.no_active or u >= args.active_users else ("random", *active_candidates)
            for q in queries:
                # pairwise: MLE and posterior mean
                user = SimulatedUser(w_star, rationality=args.rationality, seed=base + 2)
                n_max = max(pairwise_n)
                sess = run_pairwise_session(
                    PairwiseLearner(**post),
                    rollout_for(base + 1),
                    user,
                    n_max,
                    active=q != "random",
                    pool_size=active_candidates.get(q, (16, 6))[0],
                    seed=base + 3,
                    objectives=objectives,
                )
                for n in pairwise_n:
                    d = prefix_pairwise(sess.data, n)
                    for name, kw in (("MLE (paper)", dict(estimator="mle")), ("posterior mean (default)", post)):
                        if name not in pairwise_estimators:
                            continue
                        w = PairwiseLearner(**kw, seed=u).fit(d).weights if d.num_labelled else uniform
                        add(("pairwise", 1, n, q, name), w)
                        if q == "random" and u < args.active_users and not args.no_active:
                            add(("pairwise", 1, n, "random-of-active-users", name), w)
                # group: every variant on the same sessions (active sessions: the default learner picks)
                for m, ns in group_n.items():
                    if q != "random" and m != 2:
                        continue
                    user = SimulatedUser(w_star, rationality=args.rationality, seed=base + 5 + m)
                    sess = run_group_session(
                        GroupComparisonLearner(**default, **post),
                        rollout_for(base + 4 + m),
                        user,
                        max(ns),
                        m,
                        active=q != "random",
                        num_candidates=active_candidates.get(q, (16, 6))[1],
                        seed=base + 6 + m,
                        objectives=objectives,
                    )
                    for n in ns:
                        d = prefix_group(sess.data, n)
                        out.setdefault((conc, "labelled", m, n, q, "-"), []).append(d.num_labelled)
                        names = variants if q == "random" else {"posterior, informative skips (default)": default}
                        for name, kw in names.items():
                            learner = GroupComparisonLearner(**kw, **({} if kw["estimator"] == "mle" else post), seed=u)
                            w = learner.fit(d).weights if (d.num_labelled or learner.informative_skips) else uniform
                            add(("group", m, n, q, name), w)
                            if q == "random" and u < args.active_users and not args.no_active:
                                add(("group", m, n, "random-of-active-users", name), w)
            if progress is not None:
                progress(conc, u)
        print(f"  random users α={conc} done", flush=True)
    return out


def random_users_report(ru: dict, args) -> list[str]:
    def cell(conc, *key):
        v = ru.get((conc, *key))
        return "–" if v is None else f"{np.mean(v):.3f}"

    lines = [
        "",
        f"### Random-w* users: w* ~ Dirichlet(α), {args.users} users per α (issue 13)",
        "",
        "Same synthetic trajectories and Bradley–Terry users (β = "
        f"{args.rationality:g}, α-rule 2/3) as above, but w* drawn at random instead of the five scenarios; "
        "mean cosine to w* over the users. Every estimator sees the same sessions (queries drawn at random, "
        "or actively by expected information under the default learner's posterior). *Before* = the paper's "
        "MLE (our former default), *after* = the posterior mean with informative skips (the default now of "
        "`GroupComparisonLearner`, `PairwiseLearner` and `pbrl infer`).",
        "",
        "| method | M | N | estimator / likelihood | α = 0.3 | α = 1.0 |",
        "|---|---|---|---|---|---|",
    ]
    lines.append(
        f"| uniform guess | – | 0 | – | {cell(0.3, 'uniform', '-', 0, '-', '-')} | "
        f"{cell(1.0, 'uniform', '-', 0, '-', '-')} |"
    )
    for n in RU_PAIRWISE_N:
        for name in ("MLE (paper)", "posterior mean (default)"):
            lines.append(
                f"| pairwise | 1 | {n} | {name} | {cell(0.3, 'pairwise', 1, n, 'random', name)} | "
                f"{cell(1.0, 'pairwise', 1, n, 'random', name)} |"
            )
    for m, ns in RU_GROUP_N.items():
        for n in ns:
            for name in GROUP_VARIANTS:
                lines.append(
                    f"| group | {m} | {n} | {name} | {cell(0.3, 'group', m, n, 'random', name)} | "
                    f"{cell(1.0, 'group', m, n, 'random', name)} |"
                )
    lab = "; ".join(
        f"M={m}, N={n}: {np.mean(ru[(1.0, 'labelled', m, n, 'random', '-')]):.1f}"
        for m, ns in RU_GROUP_N.items()
        for n in ns
    )
    lines += [
        "",
        f"Group queries labelled (not skipped) per session, α = 1.0 users, random queries: {lab}. The "
        "skipped ones inform only the *informative skips* row (a skip under the α-rule says the groups' "
        "pairs disagree, i.e. wᵀΔr is small).",
    ]
    dflt = "posterior, informative skips (default)"
    goals = []
    for conc in (0.3, 1.0):
        g10, g25 = (np.mean(ru[(conc, "group", 2, n, "random", dflt)]) for n in (10, 25))
        p10, p25 = (np.mean(ru[(conc, "pairwise", 1, n, "random", "posterior mean (default)")]) for n in (10, 25))
        goals.append(
            f"α = {conc}: group M=2 N=10 {g10:.3f} (goal ≥ 0.90: {'met' if g10 >= 0.9 else 'not met'}), "
            f"N=25 {g25:.3f} (goal ≥ 0.95: {'met' if g25 >= 0.95 else 'not met'}); group M=2 vs pairwise "
            f"at the same number of labels: N=10 {g10:.3f} vs {p10:.3f}, N=25 {g25:.3f} vs {p25:.3f} "
            f"({'group ahead' if g10 > p10 and g25 > p25 else 'group not ahead at both'})"
        )
    lines += ["", "Goals of issue 13 (default estimator, random queries): " + "; ".join(goals) + "."]
    large = getattr(args, "large_candidates", None)
    if not args.no_active:
        lines += [
            "",
            f"**Active vs random queries** (default estimator; cosine to w*, α = 0.3 / α = 1.0; the first "
            f"{min(args.active_users, args.users)} users per α, random queries on the same users):",
            "",
            "| method | M | N | random | active |" + (" active, larger candidate pools |" if large else ""),
            "|---|---|---|---|---|" + ("---|" if large else ""),
        ]
        ra = "random-of-active-users"
        qs = (ra, "active", LARGE) if large else (ra, "active")
        pw = "posterior mean (default)"
        for n in RU_PAIRWISE_N:
            cells = " | ".join(
                f"{cell(0.3, 'pairwise', 1, n, q, pw)} / {cell(1.0, 'pairwise', 1, n, q, pw)}" for q in qs
            )
            lines.append(f"| pairwise | 1 | {n} | {cells} |")
        for n in RU_GROUP_N[2]:
            cells = " | ".join(f"{cell(0.3, 'group', 2, n, q, dflt)} / {cell(1.0, 'group', 2, n, q, dflt)}" for q in qs)
            lines.append(f"| group | 2 | {n} | {cells} |")
        if large:
            lines += [
                "",
                f"Larger candidate pools: {large[0]} candidate rollouts per active pairwise round and {large[1]} "
                "candidate group queries per active group round (defaults 16 / 6), on the same users.",
            ]
    return lines


def fmt(mean, std):
    return f"{mean:.3f} ± {std:.3f}"


def report(res: Results, scenarios, model, args, elapsed, lang_ok, ru=None) -> str:
    lines = [
        SECTION,
        "",
        "**Synthetic sub-reward vectors, not policy rollouts**: trajectories' summed sub-rewards come from "
        "the Pareto-support model in `pbrl/preferences/synthetic.py`; the simulated users are the five "
        "ObjectNav scenarios with **our** expert weights (`pbrl/configs/scenarios/objectnav.yaml`), "
        f"Bradley–Terry rationality β = {args.rationality:g}, group rule α = 2/3, δ = 0.05 "
        f"(Theorem 1: constraints only for M ≥ 5). {args.seeds} seed(s) × 5 users; mean ± std over the "
        f"{5 * args.seeds} (user, seed) pairs. Language rows use the offline sentence-embedding backend "
        "(all-MiniLM-L6-v2), not ChatGPT, on the paper's test instructions (deterministic, std over the "
        "5 scenarios; its fit times reuse sentence embeddings cached by earlier variants). Win rate: Table 4's formula with a simulated judge (each scenario's expert weights "
        "scoring one sampled trajectory per predicted weight vector), mean over seeds. Paper figures: "
        "Table S3 (Sim, GGI) and Table 4 (win rate), ProcTHOR ObjectNav with real users and policy.",
        "",
        f"Command: `.venv/bin/python benchmarks/weight_inference.py --seeds {args.seeds} --particles "
        f"{args.particles} --users {args.users} --active-users {args.active_users}"
        f"{' --no-active' if args.no_active else ''}`; machine: 2-core x86_64 VM, no GPU, "
        f"torch {torch.__version__}, 1 torch thread; total wall time {elapsed:.0f} s; load average "
        f"{os.getloadavg()[0]:.1f} at the end (other jobs on the machine inflate the fit times).",
        "",
        "### Paper protocol: random queries, maximum-likelihood estimate",
        "",
        "| method | M | N | Sim (ours) | GGI (ours) | win rate (sim. judge) | fit ms | paper Sim | paper GGI "
        "| paper win rate |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]

    def paper(key):
        p = PAPER.get(key)
        w = PAPER_WIN.get(key)
        return (f"{p[0]:.3f}" if p else "–", f"{p[1]:.3f}" if p else "–", f"{w:.3f}" if w else "–")

    u = res.summary(("uniform", "-", 0, "-", "-"), scenarios, model)
    lines.append(
        f"| uniform weights (reference) | – | 0 | {fmt(u[0], u[1])} | {fmt(u[2], u[3])} | {u[4]:.3f} | – | – | – | – |"
    )
    rows = [("pairwise", 1, n) for n in PAIRWISE_N] + [("group", m, n) for m, ns in GROUP_N.items() for n in ns]
    for method, m, n in rows:
        s = res.summary((method, m, n, "random", "mle"), scenarios, model)
        p = paper((method, m, n))
        lines.append(
            f"| {method} | {m} | {n} | {fmt(s[0], s[1])} | {fmt(s[2], s[3])} | {s[4]:.3f} | {s[5]:.1f} "
            f"| {p[0]} | {p[1]} | {p[2]} |"
        )
    if lang_ok:
        for variant in ("plain", "icl", "cot", "icl+cot"):
            key = ("language", variant, 1, "-", "-")
            s = res.summary(key, scenarios, model)
            p = paper(("language", variant, 1))
            name = {
                "plain": "language, offline embedding",
                "icl": "  w/ ICL",
                "cot": "  w/ CoT (clauses)",
                "icl+cot": "  w/ ICL + CoT",
            }[variant]
            lines.append(
                f"| {name} | – | 1 | {fmt(s[0], s[1])} | {fmt(s[2], s[3])} | {s[4]:.3f} | {s[5]:.1f} "
                f"| {p[0]} | {p[1]} | {p[2]} |"
            )
    lines += [
        "",
        "Paper language rows are ChatGPT (plain / ICL / CoT / ICL+CoT); ours are the offline backend.",
        "",
        "### Beyond the paper: posterior mean and active queries (Sim / GGI)",
        "",
        "| method | M | N | MLE, random | posterior mean, random | posterior + informative skips, random "
        "| MLE, active | posterior mean, active | posterior + informative skips, active | fit ms MLE / posterior |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method, m, n in rows:
        cells = []
        for q, est in (
            ("random", "mle"),
            ("random", "posterior"),
            ("random", "posterior_skips"),
            ("active", "mle"),
            ("active", "posterior"),
            ("active", "posterior_skips"),
        ):
            key = (method, m, n, q, est)
            if key in res.pred:
                s = res.summary(key, scenarios, model)
                cells.append(f"{s[0]:.3f} / {s[2]:.3f}")
            else:
                cells.append("–")
        t_mle = res.summary((method, m, n, "random", "mle"), scenarios, model)[5]
        t_post = res.summary((method, m, n, "random", "posterior"), scenarios, model)[5]
        lines.append(f"| {method} | {m} | {n} | " + " | ".join(cells) + f" | {t_mle:.1f} / {t_post:.1f} |")
    lines += [
        "",
        "Group labels given (not skipped) and half-space constraints added, mean per session "
        "(random queries): "
        + "; ".join(
            f"M={m}, N={n}: {np.mean([c[0] for c in res.counts[('group', m, n, 'random')]]):.1f} labels, "
            f"{np.mean([c[1] for c in res.counts[('group', m, n, 'random')]]):.1f} constraints"
            for m, ns in GROUP_N.items()
            for n in ns
        )
        + ".",
    ]
    if not args.no_active:
        lines += [
            "",
            f"Active pairwise sessions run to N = {args.active_pairwise_max} (`--active-pairwise-max`); "
            "each active round rolls out a pool of 16 candidate trajectories (pairwise) or 6 candidate "
            "group queries (group) and shows the one with the largest expected information I(y; w) "
            "under the current posterior (group: the default learner's, informative skips). Group "
            '"posterior mean" drops skipped queries; "+ informative skips" (the default now) uses them; '
            "pairwise users here never skip.",
        ]
    if ru is not None:
        lines += random_users_report(ru, args)
    return "\n".join(lines) + "\n"


def write_section(path: Path, text: str, section: str = SECTION) -> None:
    """Replace the ``section`` heading's section of RESULTS.md by ``text`` (append it when absent)."""
    old = path.read_text() if path.exists() else "# Benchmark results\n"
    pattern = re.compile(r"^" + re.escape(section) + r"\n.*?(?=^## |\Z)", flags=re.S | re.M)
    if pattern.search(old):
        new = pattern.sub(lambda _: text.rstrip("\n") + "\n\n", old)
    else:
        new = old.rstrip("\n") + "\n\n" + text
    path.write_text(new.rstrip("\n") + "\n")


def add_random_user_flags(ap) -> None:
    """``--random-users-only`` and ``--large-candidates``, shared with weight_inference_trajectories.py."""
    ap.add_argument(
        "--random-users-only", action="store_true", help="run only the random-w* users, into their own section"
    )
    ap.add_argument(
        "--large-candidates",
        type=int,
        nargs=2,
        default=None,
        metavar=("PAIRWISE", "GROUP"),
        help="random-w* users: also run active sessions with these candidate pools per round (defaults 16 / 6)",
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3, help="seeds per simulated user (default 3)")
    ap.add_argument("--particles", type=int, default=1000, help="SMC particles of the posterior (default 1000)")
    ap.add_argument("--rationality", type=float, default=1.0, help="simulated users' Bradley–Terry β")
    ap.add_argument(
        "--active-pairwise-max",
        type=int,
        default=100,
        help="largest N of the active pairwise sessions (default 100; 500 for the full grid)",
    )
    ap.add_argument("--no-active", action="store_true", help="skip the active-query sessions")
    add_random_user_flags(ap)
    ap.add_argument("--no-language", action="store_true", help="skip the offline language backend")
    ap.add_argument(
        "--active-users",
        type=int,
        default=8,
        help="random-w* users per α that also get active-query sessions (default 8; they are slow)",
    )
    ap.add_argument("--save-raw", type=Path, default=None, help="write the random-user cosines to this JSON file")
    ap.add_argument("--users", type=int, default=50, help="random-w* users per Dirichlet α (default 50; 0: skip)")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "RESULTS.md")
    ap.add_argument("--no-write", action="store_true", help="print only, do not update RESULTS.md")
    args = ap.parse_args(argv)
    text = run_random_users_only(args) if args.random_users_only else run(args)
    print(text)
    if not args.no_write:
        write_section(args.results, text, RU_SECTION if args.random_users_only else SECTION)
        print(f"wrote section to {args.results}")


if __name__ == "__main__":
    main()
