"""Weight inference on REAL trajectories of the env: the paper's Table 3 rows, and the demonstration
learner's speed with vs without precomputed visual features.

    .venv/bin/python benchmarks/weight_inference_trajectories.py                 # ~4 min on 2 cores
    .venv/bin/python benchmarks/weight_inference_trajectories.py --checkpoint runs/x/last.pt

Policy: ``--checkpoint`` (``load_policy``) when given. Otherwise a RANDOMLY INITIALISED policy
(state observations, raw weight encoder, GRU 64) made w-sensitive (actor gain 3 instead of 0.01, the
GRU's w inputs ×10) – not a trained policy, which the output says. Simulated users: the five
ObjectNav scenarios (our expert weights, pbrl/configs/scenarios/objectnav.yaml) × ``--seeds``.

* Trajectories for comparisons: ``--pool`` episodes of the policy (``--episode-steps`` max, small
  house preset) at weights uniform on Δ_K; a query for w gets the pool episode whose prompt is
  nearest to w (:class:`pbrl.preferences.policy_rollouts.PolicyRollouts`). The users label the
  episodes' summed sub-rewards (Bradley–Terry β, group α-rule); learners: MLE (the paper's).
* Demonstration: the user demonstrates once (N = 1): one episode of the policy sampled at w*
  (``--demo-steps`` max); DemonstrationLearner fits Eq. 1 through the same frozen policy.
* Language: the offline sentence-embedding backend on the scenarios' test instructions.
* Speed: DemonstrationLearner Adam steps on rgb demonstrations through the small CNN at 64×64 (or
  the checkpoint's policy), precomputed visual embedding vs the full policy per step, same data,
  same starts; the ratio is measured in this run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")
warnings.filterwarnings("ignore", category=UserWarning)

import weight_inference as synthetic_benchmark  # noqa: E402
from weight_inference import GROUP_VARIANTS, PAPER, fmt, write_section  # noqa: E402

from pbrl.evaluation.rollout import EpisodeRunner  # noqa: E402
from pbrl.modules.simplex import sample_dirichlet  # noqa: E402
from pbrl.preferences.demonstration import DemonstrationLearner, PolicyDemonstrator  # noqa: E402
from pbrl.preferences.group import GroupComparisonLearner  # noqa: E402
from pbrl.preferences.metrics import cosine_similarity, gini_index  # noqa: E402
from pbrl.preferences.pairwise import PairwiseLearner  # noqa: E402
from pbrl.preferences.policy_rollouts import PolicyRollouts  # noqa: E402
from pbrl.preferences.scenarios import load_scenarios  # noqa: E402
from pbrl.preferences.sessions import run_group_session, run_pairwise_session  # noqa: E402
from pbrl.preferences.simulated_users import SimulatedUser  # noqa: E402

SECTION = "## Weight inference on env trajectories (`benchmarks/weight_inference_trajectories.py`)"
RU_SECTION = (
    "## Weight inference on env trajectories, random-w* users only "
    "(`benchmarks/weight_inference_trajectories.py --random-users-only`)"
)
PAPER_DEMO = (0.707, 0.347)
ROWS = [("demonstration", "-", 1), ("pairwise", 1, 500), ("group", 2, 25), ("group", 5, 10)]


class RandomPolicySource:
    """A randomly initialised, w-sensitive promptable policy and envs for it (no checkpoint)."""

    def __init__(self, obs_mode="state", encoder="state_mlp", seed=0):
        self.description = (
            f"randomly initialised policy ({obs_mode} obs, {encoder} encoder, raw weight encoder, GRU 64; "
            "actor gain 3, GRU w-inputs ×10), NOT trained"
        )
        self.env_cfg = {
            "task": "objectnav",
            "obs_mode": obs_mode,
            "resolution": 64,
            "house": {"preset": "small"},
            "seed": seed,
        }
        self.model_cfg = {
            "visual_encoder": {"name": encoder},
            "weight_encoder": {"name": "raw"},
            "recurrent": {"hidden_size": 64},
        }
        self.seed, self.actor_critic = seed, None

    def make_env(self, max_steps):
        from pbrl.envs.torchrl_env import make_env
        from pbrl.training.env_factory import untrained_policy, with_recurrent_state

        env = make_env({**self.env_cfg, "max_steps": max_steps, "reward_weights": {"mode": "none"}})
        if self.actor_critic is not None:
            return with_recurrent_state(env, self.actor_critic.recurrent_state_primer())
        self.objectives = tuple(env.objectives)
        env, ac = untrained_policy(env, self.model_cfg, len(self.objectives), seed=self.seed)
        with torch.no_grad():
            torch.nn.init.orthogonal_(ac.module[1].module[0].module.weight, gain=3.0)
            ac.recurrent_core.gru.weight_ih_l0[:, -len(self.objectives) :] *= 10.0
        self.actor_critic = ac
        return env


class CheckpointSource:
    """A trained policy (``load_policy``) and envs from its own config, ``num_envs`` prompts per batch."""

    def __init__(self, path, num_envs=32, backend=None, houses=None):
        from pbrl.training.checkpoint import load_policy

        self.bundle = load_policy(path)
        self.actor_critic, self.objectives = self.bundle.actor_critic, tuple(self.bundle.objectives)
        self.overrides = {"reward_weights": {"mode": "none"}, "num_envs": int(num_envs)}
        if backend is not None:
            self.overrides["backend"] = backend
        if houses is not None:
            self.overrides["house"] = {"pool": int(houses)}
        self._envs: dict = {}
        env = self.bundle.env_config(**self.overrides)
        self.backend = env.get("backend", "maniskill")
        self.description = (
            f"checkpoint {path} (trained, {self.bundle.step:,} frames, sha256 {self.bundle.sha256[:12]}; "
            f"{env.get('obs_mode')} obs, {self.backend} backend, house preset {env['house'].get('preset')} "
            f"({env['house'].get('split', 'train')} split, pool {env['house'].get('pool')}), "
            f"≤ {env.get('max_steps')} steps, {num_envs} envs per batch)"
        )

    def make_env(self, max_steps):
        """One env per episode cap, shared by the runners: its house cache is built once (~1 s a house here)."""
        if max_steps not in self._envs:
            extra = {} if max_steps is None else {"max_steps": max_steps}
            self._envs[max_steps] = self.bundle.make_env(**self.overrides, **extra)
        return self._envs[max_steps]


def runner(source, max_steps):
    env = source.make_env(max_steps)
    return EpisodeRunner(
        env, source.actor_critic.get_policy_operator(), source.objectives, deterministic=False, keep_trajectory=True
    )


def speed(source_factory, args) -> dict:
    """Adam steps per second of the demonstration learner, precomputed features vs full forward."""
    source = source_factory()
    demos = PolicyDemonstrator(runner(source, args.speed_demo_steps), seed=123)
    episodes = [demos(np.full(len(source.objectives), 1 / len(source.objectives))) for _ in range(args.speed_demos)]
    out = {"steps": sum(e.shape[0] for e in episodes), "policy": source.description}
    w = torch.full((3, len(source.objectives)), 1 / len(source.objectives))
    losses = {}
    for precompute in (True, False):
        learner = DemonstrationLearner(
            source.actor_critic,
            num_starts=3,
            max_steps=args.speed_adam_steps,
            tolerance=0.0,
            precompute_visual=precompute,
            progress=False,
        )
        t = time.perf_counter()
        est = learner.fit(episodes)
        out["precomputed" if precompute else "full"] = (time.perf_counter() - t) / est.info["adam_steps"]
        losses[precompute] = learner.loss(w, learner.prepare(episodes)).detach()
    out["loss_max_abs_diff"] = float((losses[True] - losses[False]).abs().max())
    return out


def run(args) -> str:
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    if args.checkpoint:
        source = CheckpointSource(args.checkpoint, num_envs=args.batch, backend=args.backend, houses=args.houses)
        speed_source = lambda: source  # noqa: E731
    else:
        source = RandomPolicySource()
        speed_source = lambda: RandomPolicySource(obs_mode="rgb", encoder="small_cnn")  # noqa: E731
    scenarios = load_scenarios("objectnav")
    # the users and learners read the sums in the checkpoint's units, as `pbrl infer` does (comparisons.units)
    units = source.bundle.objective_units() if args.checkpoint and args.units == "policy" else None
    pool = PolicyRollouts(runner(source, args.episode_steps), seed=10_000, pool_size=args.pool, units=units)
    if units is not None:
        source.description += ", sums in its units " + " / ".join(f"{u:g}" for u in units)
    t_pool = time.perf_counter() - t0
    if args.random_users_only:  # e.g. to compare active-query settings without the paper rows
        ru = env_random_users(args, source, pool)
        head = [
            RU_SECTION,
            "",
            f"**Policy: {source.description}.** Command: `.venv/bin/python benchmarks/"
            f"weight_inference_trajectories.py {' '.join(sys.argv[1:])}`; 2-core x86_64 VM shared with other jobs, "
            f"no GPU, torch {torch.__version__}, 1 thread; total {time.perf_counter() - t0:.0f} s.",
        ]
        return "\n".join(head + random_users_lines(ru, args)) + "\n"
    demonstrator = PolicyDemonstrator(runner(source, args.demo_steps), seed=20_000)
    res: dict = {}
    demo_lengths = []
    for seed in range(args.seeds):
        for si, sc in enumerate(scenarios):
            base = 1000 * seed + 10 * si
            user = SimulatedUser(sc.expert_weights, rationality=args.rationality, seed=base + 1)
            t = time.perf_counter()
            demo = user.demonstrate(demonstrator)
            demo_lengths.append(demo.shape[0])
            w = (
                DemonstrationLearner(source.actor_critic, num_starts=args.starts, progress=False, seed=base)
                .fit(demo)
                .weights
            )
            res.setdefault(("demonstration", "-", 1), []).append((w, sc.expert_weights, time.perf_counter() - t))
            t = time.perf_counter()
            sess = run_pairwise_session(
                PairwiseLearner(estimator="mle", seed=seed),
                pool,
                user,
                500,
                seed=base + 2,
                objectives=source.objectives,
            )
            res.setdefault(("pairwise", 1, 500), []).append(
                (sess.estimates[500].weights, sc.expert_weights, sess.fit_seconds[500])
            )
            for m, n in ((2, 25), (5, 10)):
                learner = GroupComparisonLearner(
                    estimator="mle", seed=seed
                )  # the paper's estimator (the default is the posterior mean)
                sess = run_group_session(learner, pool, user, n, m, seed=base + 3 + m, objectives=source.objectives)
                w = sess.estimates[n].weights if n in sess.estimates else np.full(len(source.objectives), 0.2)
                res.setdefault(("group", m, n), []).append((w, sc.expert_weights, sess.fit_seconds.get(n, 0.0)))
        print(f"  seed {seed} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    lang = None
    if not args.no_language:
        from pbrl.preferences.embedding_backend import EmbeddingBackend
        from pbrl.preferences.language import LanguageLearner

        backend = EmbeddingBackend()
        lang = {}
        for variant in ("plain", "icl", "cot", "icl+cot"):
            learner = LanguageLearner(backend, variant=variant)
            lang[variant] = [(learner.fit(sc.instruction).weights, sc.expert_weights, 0.0) for sc in scenarios]
    sp = speed(speed_source, args)
    ru = None
    if args.checkpoint and args.users > 0:
        ru = env_random_users(args, source, pool)
    return report(args, source, pool, res, lang, sp, demo_lengths, t_pool, time.perf_counter() - t0, ru)


RU_PAIRWISE_N = (10, 25, 50)
RU_GROUP_N = {2: (10, 25)}
DEFAULT = "posterior, informative skips (default)"
PAIRWISE_DEFAULT = "posterior mean (default)"


def prompt_sensitivity(source, args) -> dict:
    """How much the policy's episodes depend on the prompt: the same starts (and action-sampling noise)
    rolled out under several prompts, against the spread across starts."""
    k, b = len(source.objectives), args.batch
    prompts = np.vstack([np.full(k, 1 / k), np.eye(k), sample_dirichlet(k, 4, rng=77)])
    runs = runner(source, args.episode_steps)
    r = np.stack(  # (prompts, starts, K)
        [
            [[e.sub_rewards[o] for o in source.objectives] for e in runs.run_each(np.tile(w, (b, 1)), seed=90_000)]
            for w in prompts
        ]
    )
    return {
        "starts": b,
        "prompts": len(prompts),
        "within": r.std(0).mean(0),  # spread over prompts, same start
        "across": r.mean(0).std(0),  # spread over starts
        "identical": float((np.abs(r[1:] - r[0]).sum(-1) < 1e-6).mean()),
    }


def env_random_users(args, source, pool) -> dict:
    """The synthetic benchmark's random-w* protocol (w* ~ Dirichlet(α), α ∈ {0.3, 1}) on the pool's episodes."""
    demonstrator = PolicyDemonstrator(runner(source, args.demo_steps), seed=30_000)

    def demonstrate(user, seed):
        learner = DemonstrationLearner(source.actor_critic, num_starts=args.starts, progress=False, seed=seed)
        return learner.fit(user.demonstrate(demonstrator)).weights

    t0 = time.perf_counter()
    ru = synthetic_benchmark.random_users(
        args,
        rollout_for=lambda _seed: pool,
        objectives=source.objectives,
        pairwise_n=RU_PAIRWISE_N,
        group_n=RU_GROUP_N,
        variants={DEFAULT: GROUP_VARIANTS[DEFAULT]},
        pairwise_estimators=(PAIRWISE_DEFAULT,),
        demonstrate=demonstrate,
        active_candidates=active_candidates(args),
        progress=lambda conc, u: (
            print(f"    α={conc} user {u} ({time.perf_counter() - t0:.0f} s)", flush=True) if u % 10 == 9 else None
        ),
    )
    ru["seconds"] = time.perf_counter() - t0
    ru["sensitivity"] = prompt_sensitivity(source, args)
    queries = sample_dirichlet(len(source.objectives), 2000, rng=78)
    nearest = np.sqrt(((queries[:, None] - pool.pool_weights[None]) ** 2).sum(-1)).min(1)
    ru["nearest"] = (float(nearest.mean()), float(np.linalg.norm(queries[:1000] - queries[1000:], axis=1).mean()))
    return ru


def active_candidates(args) -> dict:
    """Active query variants: the sessions' defaults, plus ``--large-candidates`` when given."""
    out = {"active": (16, 6)}
    if args.large_candidates:
        out[LARGE] = tuple(args.large_candidates)
    return out


LARGE = "active, larger candidate pools"


def first_reaching(ru, conc, method, m, ns, queries, name, target=0.9):
    """The smallest N of ``ns`` whose mean cosine reaches ``target`` (None: none does)."""
    for n in ns:
        v = ru.get((conc, method, m, n, queries, name))
        if v is not None and np.mean(v) >= target:
            return n
    return None


def random_users_lines(ru, args) -> list[str]:
    def cell(conc, *key):
        v = ru.get((conc, *key))
        return "–" if v is None else f"{np.mean(v):.3f} ± {np.std(v):.3f}"

    sens, (near, between) = ru["sensitivity"], ru["nearest"]
    obj = "time / path / house / object / safety"
    lines = [
        "",
        f"### Random-w* users on the trained policy's episodes: w* ~ Dirichlet(α), {args.users} users per α (issue 13)",
        "",
        "The synthetic benchmark's random-w* protocol (`weight_inference.random_users`: the same w* draws, "
        "Bradley–Terry users β = "
        f"{args.rationality:g}, α-rule 2/3, library sessions and learners), with the trajectories replaced by "
        f"the pool of {args.pool} real episodes above (each query's trajectory: the pool episode whose prompt "
        f"is nearest to the query's w; mean distance from a uniform query to its nearest pool prompt {near:.3f}, "
        f"against {between:.3f} between two uniform prompts). Default estimators only: posterior mean "
        f"({args.particles} particles; group: informative skips). Demonstration: one episode of the policy "
        f"sampled at w* (≤ {args.demo_steps or 'the checkpoint’s'} steps), {args.starts} Adam starts. Mean ± std "
        f"of cos(ŵ, w*) over the users; {ru['seconds']:.0f} s.",
        "",
        "| method | M | N | queries | α = 0.3 | α = 1.0 |",
        "|---|---|---|---|---|---|",
        f"| uniform guess | – | 0 | – | {cell(0.3, 'uniform', '-', 0, '-', '-')} | "
        f"{cell(1.0, 'uniform', '-', 0, '-', '-')} |",
        f"| demonstration | – | 1 | – | {cell(0.3, 'demonstration', '-', 1, '-', '-')} | "
        f"{cell(1.0, 'demonstration', '-', 1, '-', '-')} |",
    ]
    for n in RU_PAIRWISE_N:
        lines.append(
            f"| pairwise | 1 | {n} | random | {cell(0.3, 'pairwise', 1, n, 'random', PAIRWISE_DEFAULT)} | "
            f"{cell(1.0, 'pairwise', 1, n, 'random', PAIRWISE_DEFAULT)} |"
        )
    for m, ns in RU_GROUP_N.items():
        for n in ns:
            lines.append(
                f"| group | {m} | {n} | random | {cell(0.3, 'group', m, n, 'random', DEFAULT)} | "
                f"{cell(1.0, 'group', m, n, 'random', DEFAULT)} |"
            )
    active = not args.no_active and args.active_users > 0
    if active:
        ra, na = "random-of-active-users", min(args.active_users, args.users)
        names = {ra: "random", "active": "active (16 / 6 candidates)"}
        if args.large_candidates:
            names[LARGE] = f"active ({args.large_candidates[0]} / {args.large_candidates[1]} candidates)"
        for n in RU_PAIRWISE_N:
            for q in names:
                lines.append(
                    f"| pairwise | 1 | {n} | {names[q]} (first {na} users) | "
                    f"{cell(0.3, 'pairwise', 1, n, q, PAIRWISE_DEFAULT)} | {cell(1.0, 'pairwise', 1, n, q, PAIRWISE_DEFAULT)} |"
                )
        for n in RU_GROUP_N[2]:
            for q in names:
                lines.append(
                    f"| group | 2 | {n} | {names[q]} (first {na} users) | "
                    f"{cell(0.3, 'group', 2, n, q, DEFAULT)} | {cell(1.0, 'group', 2, n, q, DEFAULT)} |"
                )
    lab = "; ".join(
        f"α = {c}, N = {n}: {np.mean(ru[(c, 'labelled', 2, n, 'random', '-')]):.1f}"
        for c in (0.3, 1.0)
        for n in RU_GROUP_N[2]
    )
    lines += [
        "",
        f"Group M = 2 queries labelled (not skipped) per session, random queries: {lab}.",
        "",
        f"**How much the episodes depend on the prompt** ({sens['starts']} starts, each rolled out under "
        f"{sens['prompts']} prompts – uniform, the 5 vertices, 4 uniform draws – with the same action-sampling "
        f"noise): std of the summed sub-rewards over prompts for the same start ({obj}) "
        + ", ".join(f"{x:.3f}" for x in sens["within"])
        + "; std over starts "
        + ", ".join(f"{x:.3f}" for x in sens["across"])
        + f". {100 * sens['identical']:.0f} % of the (start, prompt) episodes are identical to the same start's "
        "uniform-prompt episode.",
    ]
    goals = []
    for conc in (0.3, 1.0):
        g = {n: np.mean(ru[(conc, "group", 2, n, "random", DEFAULT)]) for n in RU_GROUP_N[2]}
        pw = {n: np.mean(ru[(conc, "pairwise", 1, n, "random", PAIRWISE_DEFAULT)]) for n in RU_PAIRWISE_N}
        demo = np.mean(ru[(conc, "demonstration", "-", 1, "-", "-")])
        text = (
            f"α = {conc}: group M=2 N=10 {g[10]:.3f} (goal ≥ 0.90: {'met' if g[10] >= 0.9 else f'missed by {0.9 - g[10]:.3f}'}), "
            f"N=25 {g[25]:.3f} (goal ≥ 0.95: {'met' if g[25] >= 0.95 else f'missed by {0.95 - g[25]:.3f}'}); "
            f"group vs pairwise at the same number of labels: N=10 {g[10]:.3f} vs {pw[10]:.3f}, N=25 {g[25]:.3f} "
            f"vs {pw[25]:.3f} ({'group ahead at both' if g[10] > pw[10] and g[25] > pw[25] else 'group not ahead at both'}); "
            f"demonstration {demo:.3f} (goal ≥ 0.85: {'met' if demo >= 0.85 else f'missed by {0.85 - demo:.3f}'})"
        )
        if active:
            for method, m, ns, name in (
                ("pairwise", 1, RU_PAIRWISE_N, PAIRWISE_DEFAULT),
                ("group", 2, RU_GROUP_N[2], DEFAULT),
            ):
                nr = first_reaching(ru, conc, method, m, ns, ra, name)
                reach = [first_reaching(ru, conc, method, m, ns, q, name) for q in names if q != ra]
                text += (
                    f"; {method} reaches 0.9 at N = {nr or '>' + str(max(ns))} (random) / "
                    + " / ".join(str(x or ">" + str(max(ns))) for x in reach)
                    + f" ({' / '.join(v for q, v in names.items() if q != ra)})"
                )
        goals.append(text)
    lines += ["", "Goals of issue 13 (default estimators): " + "; ".join(goals) + "."]
    return lines


def summary(rows):
    sims = [cosine_similarity(w, e) for w, e, _ in rows]
    ggis = [gini_index(w) for w, _, _ in rows]
    return np.mean(sims), np.std(sims), np.mean(ggis), np.std(ggis), 1e3 * np.mean([s for _, _, s in rows])


def report(args, source, pool, res, lang, sp, demo_lengths, t_pool, elapsed, ru=None) -> str:
    r = pool.pool_returns
    uniform = np.full(5, 0.2)
    u_sim = np.mean([cosine_similarity(uniform, sc.expert_weights) for sc in load_scenarios("objectnav")])
    lines = [
        SECTION,
        "",
        f"**Policy: {source.description}.** Trajectories are real episodes of `PBRL-ObjectNav-v0` (small house "
        f"preset, state observations, ≤ {args.episode_steps or 'the checkpoint’s'} steps): a pool of {args.pool} episodes at weights "
        "uniform on Δ_K, each query answered with the pool episode whose prompt is nearest to the query's "
        "weights. Pool sub-reward sums (mean ± std per objective, time / path / house / object / safety): "
        + ", ".join(f"{m:.2f} ± {s:.2f}" for m, s in zip(r.mean(0), r.std(0)))
        + ". "
        f"Simulated users: the 5 ObjectNav scenarios (**our** expert weights) × {args.seeds} seed(s), "
        f"Bradley–Terry β = {args.rationality:g}, group α = 2/3, δ = 0.05; MLE estimates (the paper's). "
        f"Demonstration: one episode sampled from the policy at w* (≤ {args.demo_steps or 'the checkpoint’s'} steps; mean length "
        f"{np.mean(demo_lengths):.1f}), {args.starts} Adam starts. Language: offline sentence-embedding backend, "
        "not ChatGPT. Paper: Table 3 / S3, ProcTHOR ObjectNav, real users, trained policy.",
        "",
        f"Command: `.venv/bin/python benchmarks/weight_inference_trajectories.py {' '.join(sys.argv[1:])}`; 2-core x86_64 VM shared "
        f"with other jobs (load average {os.getloadavg()[0]:.1f} at the end), no GPU, torch {torch.__version__}, 1 thread; "
        f"pool {t_pool:.0f} s, total {elapsed:.0f} s.",
        "",
        "| method | M | N | Sim (ours) | GGI (ours) | fit ms | paper Sim | paper GGI |",
        "|---|---|---|---|---|---|---|---|",
        f"| uniform weights (reference) | – | 0 | {u_sim:.3f} | 0.000 | – | – | – |",
    ]
    for key in ROWS:
        s = summary(res[key])
        p = PAPER_DEMO if key[0] == "demonstration" else PAPER[key]
        lines.append(
            f"| {key[0]} | {key[1]} | {key[2]} | {fmt(s[0], s[1])} | {fmt(s[2], s[3])} | {s[4]:.0f} "
            f"| {p[0]:.3f} | {p[1]:.3f} |"
        )
    if lang:
        for variant, rows in lang.items():
            s = summary(rows)
            p = PAPER[("language", variant, 1)]
            lines.append(
                f"| language, offline, {variant} | – | 1 | {fmt(s[0], s[1])} | {fmt(s[2], s[3])} | – "
                f"| {p[0]:.3f} | {p[1]:.3f} |"
            )
    lines += [
        "",
        "Demonstration fit ms includes the demonstration's rollout. Paper language rows are ChatGPT "
        "(plain / ICL / CoT / ICL+CoT).",
    ]
    if not args.checkpoint:
        lines += [
            "",
            "Reading (random-init policy): an untrained policy's episodes barely depend on their prompt, so "
            "the group queries' premise – trajectories from G₁ and G₂ differ systematically – fails and the "
            "group rows fall below the uniform reference; pairwise labels on the episodes' own sub-rewards "
            "do not need that premise. These rows are a pipeline check on real episodes, not a reproduction: "
            "rerun with `--checkpoint` once a trained policy exists.",
        ]
    lines += [
        "",
        f"**Demonstration learner speed** ({sp['policy']}; {args.speed_demos} demonstrations, {sp['steps']} steps in all, "
        f"3 starts, {args.speed_adam_steps} Adam steps): precomputed visual embedding "
        f"{1e3 * sp['precomputed']:.0f} ms/step vs full policy forward {1e3 * sp['full']:.0f} ms/step – "
        f"**{sp['full'] / sp['precomputed']:.1f}× faster**; the two losses agree to "
        f"{sp['loss_max_abs_diff']:.1e}.",
    ]
    if ru is not None:
        lines += random_users_lines(ru, args)
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default=None, help="trained policy (load_policy); default: random-init policy")
    ap.add_argument("--seeds", type=int, default=1, help="seeds per simulated user (default 1)")
    ap.add_argument("--pool", type=int, default=40, help="policy episodes in the trajectory pool (default 40)")
    ap.add_argument(
        "--episode-steps", type=int, default=None, help="pool episode length cap (default 40; checkpoint: its own)"
    )
    ap.add_argument(
        "--demo-steps", type=int, default=None, help="demonstration length cap (default 60; checkpoint: its own)"
    )
    ap.add_argument("--batch", type=int, default=32, help="checkpoint: envs per batch, one prompt each (default 32)")
    ap.add_argument("--backend", default=None, help="checkpoint: env backend override (default: the checkpoint's)")
    ap.add_argument("--houses", type=int, default=None, help="checkpoint: house pool override (default: its own)")
    ap.add_argument("--users", type=int, default=50, help="checkpoint: random-w* users per Dirichlet α (0: skip)")
    ap.add_argument("--active-users", type=int, default=10, help="random-w* users per α with active sessions too")
    ap.add_argument("--no-active", action="store_true", help="skip the random-w* active-query sessions")
    synthetic_benchmark.add_random_user_flags(ap)
    ap.add_argument("--particles", type=int, default=1000, help="SMC particles of the posterior (default 1000)")
    ap.add_argument("--starts", type=int, default=4, help="demonstration learner's Adam starts (default 4)")
    ap.add_argument("--rationality", type=float, default=1.0, help="simulated users' Bradley–Terry β")
    ap.add_argument(
        "--units",
        choices=("policy", "raw"),
        default="policy",
        help="checkpoint: sub-reward sums in the policy's units (default, as pbrl infer) or raw",
    )
    ap.add_argument("--speed-demo-steps", type=int, default=30, help="speed test: demonstration length cap")
    ap.add_argument("--speed-demos", type=int, default=6, help="speed test: number of demonstrations")
    ap.add_argument("--speed-adam-steps", type=int, default=10, help="speed test: Adam steps per path")
    ap.add_argument("--no-language", action="store_true")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "RESULTS.md")
    ap.add_argument("--no-write", action="store_true", help="print only, do not update RESULTS.md")
    args = ap.parse_args(argv)
    if not args.checkpoint:
        args.episode_steps, args.demo_steps = args.episode_steps or 40, args.demo_steps or 60
    if args.random_users_only and not args.checkpoint:
        ap.error("--random-users-only needs --checkpoint")
    text = run(args)
    print(text)
    if not args.no_write:
        write_section(args.results, text, RU_SECTION if args.random_users_only else SECTION)
        print(f"wrote section to {args.results}")


if __name__ == "__main__":
    main()
