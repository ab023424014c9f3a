"""The paper's evaluation figures (matplotlib, Agg): weight sweeps (Fig. 4a), Pareto fronts
(Supplementary Fig. 7–8), and one episode's paths under several ``w`` on the top-down map (Fig. 4b)
with videos of the agent's view.

Each figure has a pure drawing function (data in, PNG out) and a runner that collects its data with
an :class:`~pbrl.evaluation.rollout.EpisodeRunner` (``pbrl eval plots=[sweep,pareto,paths]``).
Sub-rewards are per-episode sums averaged over episodes, z-normalised per objective across the
points of the figure (as the paper's figures and tables).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from pbrl.evaluation.table import OBJECTIVE_TITLES, prioritized_weights, sweep_weights, z_normalize

log = logging.getLogger(__name__)

#: Objective pairs of the paper's Pareto figures (Supplementary Fig. 7 ObjectNav, Fig. 8 FleeNav).
PAPER_PARETO_PAIRS = {
    5: [
        ("time_efficiency", "house_exploration"),
        ("path_efficiency", "house_exploration"),
        ("path_efficiency", "safety"),
        ("time_efficiency", "path_efficiency"),
    ],
    3: [("time_efficiency", "house_exploration")],
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _title(o: str) -> str:
    return OBJECTIVE_TITLES.get(o, o)


# ----------------------------------------------------------------------------- pure parts
def pareto_front(points: torch.Tensor) -> torch.Tensor:
    """bool ``[M]``: the points no other point dominates (≥ in every column and > in one; maximise all)."""
    p = torch.as_tensor(points, dtype=torch.float64)
    ge = (p[None, :, :] >= p[:, None, :]).all(-1)  # ge[i, j]: j ≥ i everywhere
    gt = (p[None, :, :] > p[:, None, :]).any(-1)
    return ~(ge & gt).any(1)


def plot_sweep(values: Sequence[float], objectives: Sequence[str], sweeps: dict[str, torch.Tensor], path: Path) -> Path:
    """Fig. 4a. ``sweeps[o]``: ``[P, K]`` mean sub-rewards with ``w[o] = values[p]`` (others equal).

    First panel: each swept objective's own normalised sub-reward against its weight; then one panel
    per swept objective with every objective's normalised sub-reward (the trade-offs).
    """
    plt = _pyplot()
    x = np.asarray(values, dtype=float)
    fig, axes = plt.subplots(1, len(sweeps) + 1, figsize=(3.6 * (len(sweeps) + 1), 3.2), squeeze=False)
    own, rest = axes[0, 0], axes[0, 1:]
    norm = {o: z_normalize(v).numpy() for o, v in sweeps.items()}
    for o, z in norm.items():
        own.plot(x, z[:, list(objectives).index(o)], marker="o", label=_title(o))
    own.set(title="each objective vs its own weight", xlabel="weight of the objective", ylabel="normalised sub-reward")
    own.legend(fontsize=7)
    for ax, (o, z) in zip(rest, norm.items()):
        for k, name in enumerate(objectives):
            ax.plot(x, z[:, k], marker="o", lw=2.5 if name == o else 1.0, label=_title(name))
        ax.set(title=f"prioritising {_title(o)}", xlabel=f"weight of {_title(o)}")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_pareto(
    points: torch.Tensor,
    objectives: Sequence[str],
    pairs: Sequence[tuple[str, str]],
    path: Path,
    labels: Sequence[str | None] | None = None,
) -> Path:
    """Supplementary Fig. 7–8: for each pair, normalised sub-rewards per sampled ``w``, front highlighted.

    ``points``: ``[M, K]`` mean sub-rewards, one row per weight vector; ``labels``: an optional name
    per point (e.g. the prioritised objective) to annotate.
    """
    plt = _pyplot()
    z = z_normalize(points)
    fig, axes = plt.subplots(1, len(pairs), figsize=(3.8 * len(pairs), 3.6), squeeze=False)
    for ax, (a, b) in zip(axes[0], pairs):
        xy = z[:, [list(objectives).index(a), list(objectives).index(b)]]
        front = pareto_front(xy)
        ax.scatter(xy[~front, 0], xy[~front, 1], s=18, color="0.6", label="dominated")
        f = xy[front]
        f = f[f[:, 0].argsort()]
        ax.plot(f[:, 0], f[:, 1], "-o", color="tab:red", ms=5, label="Pareto front")
        for i, lab in enumerate(labels or []):
            if lab:
                ax.annotate(
                    lab, (float(xy[i, 0]), float(xy[i, 1])), fontsize=6, xytext=(3, 3), textcoords="offset points"
                )
        ax.set(xlabel=_title(a), ylabel=_title(b), title=f"{_title(a)} vs {_title(b)}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# ----------------------------------------------------------------------------- config checks
def pareto_pairs(c: dict, objectives: Sequence[str]) -> list[tuple[str, str]]:
    pairs = c["pareto"]["pairs"]
    if pairs == "auto":
        pairs = PAPER_PARETO_PAIRS.get(len(objectives)) or [(objectives[0], objectives[1])]
    out = []
    for pair in pairs:
        if len(pair) != 2 or pair[0] == pair[1]:
            raise ValueError(f"a Pareto pair needs two different objectives, got {list(pair)}")
        for o in pair:
            if o not in objectives:
                raise ValueError(
                    f"unknown objective {o!r} in Pareto pair {list(pair)}; objectives: {', '.join(objectives)}"
                )
        out.append((pair[0], pair[1]))
    return out


def sweep_objectives(c: dict, objectives: Sequence[str]) -> list[str]:
    chosen = list(objectives) if c["sweep"]["objectives"] == "all" else list(c["sweep"]["objectives"])
    for o in chosen:
        if o not in objectives:
            raise ValueError(f"unknown objective {o!r} in sweep.objectives; objectives: {', '.join(objectives)}")
    return chosen


def check_plot_config(c: dict, objectives: Sequence[str]) -> None:
    """Errors naming the bad entry of the requested plots, before any episode runs."""
    plots = c["plots"] or []
    if "sweep" in plots:
        sweep_objectives(c, objectives)
        sweep_weights(objectives, objectives[0], _sweep_values(c))
    if "pareto" in plots:
        pareto_pairs(c, objectives)
        if int(c["pareto"]["samples"]) < 0:
            raise ValueError(f"pareto.samples must be >= 0, got {c['pareto']['samples']}")
    if "paths" in plots:
        prioritized_weights(objectives, c["paths"]["nu"])
        if c["paths"]["video_format"] not in ("mp4", "gif"):
            raise ValueError(f"paths.video_format must be 'mp4' or 'gif', got {c['paths']['video_format']!r}")


def _sweep_values(c: dict) -> list[float]:
    s = c["sweep"]
    if int(s["points"]) < 2:
        raise ValueError(f"sweep.points must be >= 2, got {s['points']}")
    return np.linspace(float(s["low"]), float(s["high"]), int(s["points"])).tolist()


def _episodes(c: dict, section: str) -> int:
    return int(c[section].get("episodes") or c["episodes"])


def _means(results) -> list[float]:
    keys = list(results[0].sub_rewards)
    return [sum(r.sub_rewards[k] for r in results) / len(results) for k in keys]


# ----------------------------------------------------------------------------- runners
def run_sweep(method, objectives, c: dict, out_dir: Path, starts: list[dict] | None = None) -> dict:
    """Sweep each chosen objective's weight from ``sweep.low`` to ``sweep.high`` (others equal), on
    its own seeded episodes (``starts`` of a replay are not used)."""
    from tqdm import tqdm

    values, chosen, n = _sweep_values(c), sweep_objectives(c, objectives), _episodes(c, "sweep")
    sweeps: dict[str, torch.Tensor] = {}
    returns: dict[str, list[list[float]]] = {}  # objective k's return per sweep point and episode
    weights = {o: sweep_weights(objectives, o, values) for o in chosen}
    unique: dict[tuple, list[float]] = {}  # the same w on the same seeds gives the same episodes: run it once
    for o in chosen:
        for w in weights[o]:
            unique.setdefault(tuple(round(float(x), 9) for x in w), w)
    with tqdm(total=len(unique) * n, desc="sweep", unit="episode") as bar:
        done = dict(zip(unique, method.runner.run_many(list(unique.values()), n, seed=int(c["seed"]), progress=bar)))
    for o in chosen:
        runs = [done[tuple(round(float(x), 9) for x in w)] for w in weights[o]]
        sweeps[o] = torch.tensor([_means(r) for r in runs], dtype=torch.float64)
        returns[o] = [[float(e.sub_rewards[o]) for e in r] for r in runs]
    rho = sweep_spearman(values, objectives, sweeps)
    effect = sweep_effect_size({o: (y[0], y[-1]) for o, y in returns.items()})  # the sweep's ends
    slope = {o: sweep_slope(values, y) for o, y in returns.items()}
    data = {
        "method": method.name,
        "values": values,
        "objectives": list(objectives),
        "sub_rewards": {o: v.tolist() for o, v in sweeps.items()},
        "spearman": rho,
        "effect_size": effect,
        "slope": slope,
    }
    (out_dir / "sweep.json").write_text(json.dumps(data, indent=1))
    return {
        "sweep": plot_sweep(values, objectives, sweeps, out_dir / "sweep.png"),
        "sweep_data": out_dir / "sweep.json",
    }


def sweep_spearman(values: Sequence[float], objectives: Sequence[str], sweeps: dict[str, torch.Tensor]) -> dict:
    """Per swept objective k: Spearman's rho between w_k and objective k's mean episode return at each
    sweep point (1 = the objective's return rises with every increase of its weight)."""
    from scipy.stats import spearmanr

    out = {}
    for o, rows in sweeps.items():
        y = rows[:, list(objectives).index(o)].numpy()
        r = spearmanr(values, y).statistic if np.ptp(y) > 0 else float("nan")
        out[o] = float(r)
    return out


def sweep_slope(values: Sequence[float], returns: Sequence[Sequence[float]]) -> dict[str, float]:
    """How fast objective k's return rises with w_k, and whether that is more than noise: ``returns``
    [point][episode] (every point the same episodes, in order). Each episode's least-squares slope of its
    return on w over the points, ``Σ_p (w_p − w̄)(y_pe − ȳ_e) / Σ_p (w_p − w̄)²``; returns their mean
    ``value`` (return per unit of w_k) and its standard error ``se`` over episodes.

    Spearman's ρ ranks six noisy means: one outlying episode at one point can cost a swap. The slope uses
    every point and pairs each episode with itself, so ``value / se`` says how sure the trend is, as far
    as the per-episode slopes are not heavy-tailed themselves (safety's are: check on more episodes)."""
    w = torch.as_tensor(values, dtype=torch.float64)
    y = torch.as_tensor(returns, dtype=torch.float64)
    if y.ndim != 2 or y.shape[0] != len(w) or len(w) < 2:
        raise ValueError(f"returns must be [points={len(w)} >= 2, episodes], got shape {tuple(y.shape)}")
    dw = w - w.mean()
    per_episode = (dw[:, None] * (y - y.mean(0))).sum(0) / dw.square().sum()
    n = per_episode.numel()
    se = float(per_episode.std(unbiased=True) / n**0.5) if n > 1 else 0.0
    return {"value": float(per_episode.mean()), "se": se}


def sweep_effect_size(ends: dict[str, tuple[Sequence[float], Sequence[float]]]) -> dict[str, float]:
    """Per swept objective: Cohen's d between its per-episode returns at the sweep's last and first
    weight, ``(mean_high − mean_low) / sqrt((var_low + var_high) / 2)`` (0 when both are constant).

    Spearman's ρ and promptability say whether the means are ordered; d says whether the order is
    more than episode-to-episode noise: a policy that ignores w can score ρ = 1 on differences of a
    hundredth of a standard deviation, and d then shows it."""
    out = {}
    for o, (low, high) in ends.items():
        lo, hi = np.asarray(low, np.float64), np.asarray(high, np.float64)
        sd = math.sqrt((lo.var() + hi.var()) / 2)
        diff = float(hi.mean() - lo.mean())
        out[o] = diff / sd if sd > 1e-12 else 0.0
    return out


def run_pareto(method, objectives, c: dict, out_dir: Path, starts: list[dict] | None = None) -> dict:
    """The K+1 table configurations plus ``pareto.samples`` weights drawn from Dirichlet(1), on their own
    seeded episodes (``starts`` of a replay are not used)."""
    from tqdm import tqdm

    pairs, n = pareto_pairs(c, objectives), _episodes(c, "pareto")
    k = len(objectives)
    gen = torch.Generator().manual_seed(int(c["pareto"]["seed"]))
    drawn = torch.empty(int(c["pareto"]["samples"]), k, dtype=torch.float64).exponential_(generator=gen)
    drawn = (drawn / drawn.sum(-1, keepdim=True)).tolist()
    configs = list(method.rows)  # the table's K+1 configurations (its ν)
    weights = [w for _, w in configs] + drawn
    labels = [p or "uniform" for p, _ in configs] + [None] * len(drawn)
    with tqdm(total=len(weights) * n, desc="pareto", unit="episode") as bar:
        points = torch.tensor(
            [_means(r) for r in method.runner.run_many(weights, n, seed=int(c["seed"]), progress=bar)],
            dtype=torch.float64,
        )
    data = {
        "method": method.name,
        "objectives": list(objectives),
        "weights": weights,
        "labels": labels,
        "sub_rewards": points.tolist(),
        "pairs": [list(p) for p in pairs],
    }
    (out_dir / "pareto.json").write_text(json.dumps(data, indent=1))
    return {
        "pareto": plot_pareto(points, objectives, pairs, out_dir / "pareto.png", labels),
        "pareto_data": out_dir / "pareto.json",
    }


def run_paths(method, objectives, c: dict, out_dir: Path, starts: list[dict] | None = None) -> dict:
    """One episode (seed ``paths.seed``) under the K+1 configurations with ``paths.nu`` (Fig. 4b: ν = 10).
    ``starts`` (``pbrl eval replay=``): the replayed table's first episode instead, on its seed and
    action noise, so the figure shows that table's first episode as this env plays it."""
    from pbrl.envs.houses.topdown_map import save_top_down
    from pbrl.evaluation.house_tour import write_video

    p = c["paths"]
    seed = int(p["seed"] if p.get("seed") is not None else c["seed"])
    replayed = None if starts is None else starts[:1]
    runner = method.runner
    if runner.nav is None:
        raise ValueError("paths: the top-down map needs the navigation task in this process")
    keep = runner.keep_trajectory
    runner.keep_trajectory = True
    files: dict = {}
    paths: dict[str, np.ndarray] = {}
    episodes: list[dict] = []  # paths.json: each row's episode record (as episodes.jsonl writes it)
    try:
        for prio, w in prioritized_weights(objectives, p["nu"]):
            (r,) = runner.run(w, 1, seed=seed, starts=replayed)
            label = f"prioritise {_title(prio)}" if prio else "uniform"
            traj = r.trajectory
            xy = torch.cat([traj["pose"][:, :2], traj["next", "pose"][-1:, :2]]).cpu().numpy()
            paths[f"{label} ({r.steps} steps)"] = xy
            episodes.append({"prioritized": prio, **r.to_json()})
            if p["video"] and "rgb" not in traj.keys():
                if len(paths) == 1:  # say it once
                    log.warning("paths: %s's env has no rgb observation; no agent-view videos", method.name)
            elif p["video"]:
                frames = list(torch.cat([traj["rgb"], traj["next", "rgb"][-1:]]).cpu().numpy())
                name = f"paths_{prio or 'uniform'}.{p['video_format']}"
                files[f"video_{prio or 'uniform'}"] = write_video(frames, out_dir / name)
        house = runner.nav.houses[0]
        title = f"{method.name} · {house.preset} house {house.seed} · seed {seed}" + (
            f" · goal {r.goal}" if r.goal else ""
        )
        files["paths"] = save_top_down(house, out_dir / "paths.png", paths=paths, title=title, highlight=r.goal)
        files["paths_data"] = out_dir / "paths.json"
        files["paths_data"].write_text(json.dumps(episodes, indent=1))
    finally:
        runner.keep_trajectory = keep
    return files


PLOT_RUNNERS = {"sweep": run_sweep, "pareto": run_pareto, "paths": run_paths}
