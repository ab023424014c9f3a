"""The paper's prioritisation table (Tables 1–2, S1–S2) and the promptability score, as pure functions.

A method is evaluated under K+1 reward-weight configurations: uniform, and each objective
prioritised ν times the others (``w_k = ν / (ν + K − 1)``, ``w_j = 1 / (ν + K − 1)``). A row holds the
means over episodes of the task metrics and of the per-episode summed sub-rewards; each sub-reward
column is then z-normalised across *all* rows of the table (all methods), ``z = (x − mean) / std``
with the population std (a constant column becomes 0). The best value of every column is marked.

Promptability score of a method: the number of objectives k for which the row prioritising k has
the strictly highest value of sub-reward k among that method's rows (the paper's policy: 5/5 in
ObjectNav, 3/3 in FleeNav). The z-normalisation is monotone per column, so raw and normalised
values give the same score.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import torch

from pbrl.training.config import spiked_weights  # the weights Prioritized EmbCLIP is trained with

__all__ = [
    "METRIC_COLUMNS",
    "OBJECTIVE_TITLES",
    "EvalTable",
    "TableRow",
    "build_table",
    "default_nu",
    "margin_gaps",
    "prioritized_weights",
    "promptability",
    "promptability_margins",
    "row_from_episodes",
    "sweep_weights",
    "z_normalize",
]

#: (metric key, column title, +1 higher is better / -1 lower is better), per task (paper Tables 1 and 2).
METRIC_COLUMNS = {
    "objectnav": (
        ("success", "Success", 1),
        ("spl", "SPL", 1),
        ("distance_to_goal", "Distance to Goal", -1),
        ("episode_length", "Episode Length", -1),
    ),
    "fleenav": (
        ("success", "Success ℓ/ℓmax", 1),
        ("plopl", "PLOPL", 1),
        ("distance_to_furthest", "Distance to Furthest", -1),
        ("episode_length", "Episode Length", -1),
    ),
}
OBJECTIVE_TITLES = {
    "time_efficiency": "Time Efficiency",
    "path_efficiency": "Path Efficiency",
    "house_exploration": "House Exploration",
    "object_exploration": "Object Exploration",
    "safety": "Safety",
    "far_from_initial": "Far From Initial",
}
#: The paper's ν: 4 in ProcTHOR ObjectNav, 3 in ProcTHOR FleeNav, 10 in RoboTHOR (Sec. 4.1, Supp. C).
PAPER_NU = {"objectnav": 4.0, "fleenav": 3.0, "robothor": 10.0}


def default_nu(task: str, preset: str | None = None) -> float:
    """The paper's ν for a task and house preset."""
    if preset == "robothor":
        return PAPER_NU["robothor"]
    if task not in PAPER_NU:
        raise ValueError(f"no default nu for task {task!r}; known: objectnav, fleenav")
    return PAPER_NU[task]


def _check_nu(nu: float) -> float:
    nu = float(nu)
    if not nu > 0 or nu != nu or nu == float("inf"):
        raise ValueError(
            f"nu (how many times the prioritised objective outweighs the others) must be a finite number > 0, got {nu}"
        )
    return nu


def prioritized_weights(objectives: Sequence[str], nu: float) -> list[tuple[str | None, list[float]]]:
    """The K+1 configurations ``[(None, uniform), (objective_k, w prioritising k ν×), ...]``."""
    nu, k = _check_nu(nu), len(objectives)
    if k < 1:
        raise ValueError("need at least one objective")
    return [(None, [1.0 / k] * k)] + [(name, spiked_weights(k, i, nu)) for i, name in enumerate(objectives)]


def sweep_weights(objectives: Sequence[str], objective: str, values: Iterable[float]) -> list[list[float]]:
    """``w`` with ``w[objective] = v`` and the others equal (``(1 − v) / (K − 1)``), for each v (Fig. 4a)."""
    if objective not in objectives:
        raise ValueError(f"unknown objective {objective!r}; objectives: {', '.join(objectives)}")
    k, i = len(objectives), list(objectives).index(objective)
    out = []
    for v in values:
        v = float(v)
        if not 0.0 <= v <= 1.0 or (k == 1 and v != 1.0):
            raise ValueError(f"a swept weight must lie in [0, 1] (and be 1 when K = 1), got {v}")
        out.append([v if j == i else (1.0 - v) / (k - 1) for j in range(k)])
    return out


def z_normalize(values: torch.Tensor) -> torch.Tensor:
    """Per column: ``(x − mean) / std`` over the rows (population std); columns with std 0 become 0."""
    x = torch.as_tensor(values, dtype=torch.float64)
    mean = x.mean(0, keepdim=True)
    std = x.std(0, unbiased=False, keepdim=True) if x.shape[0] > 0 else torch.zeros_like(mean)
    return torch.where(std > 1e-12, (x - mean) / std.clamp(min=1e-12), torch.zeros_like(x))


@dataclass
class TableRow:
    """One row: a method under one weight configuration (``prioritized=None``: uniform / single objective)."""

    method: str
    prioritized: str | None
    metrics: dict[str, float]  # means over episodes
    sub_rewards: dict[str, float]  # means over episodes of the per-episode sums (raw)
    episodes: int = 0
    reward_weights: list[float] | None = None
    changed: int | None = None  # episodes that differ from the method's uniform row's (changed_episodes)
    margin: dict | None = None  # over the best other row in its objective (promptability_margins)


def changed_episodes(reference: Sequence, episodes: Sequence, tol: float = 1e-6) -> int:
    """How many of ``episodes`` differ from ``reference``'s episode of the same index (steps, or a
    summed sub-reward by more than ``tol``). Rows of one table run the same episodes on the same
    action noise (:class:`~pbrl.evaluation.rollout.EpisodeNoise`), so this counts the episodes that
    the row's ``w`` changed at all."""
    if len(reference) != len(episodes):
        raise ValueError(f"{len(episodes)} episodes against {len(reference)} of the reference row")
    return sum(
        int(a.steps != b.steps or any(abs(a.sub_rewards[k] - b.sub_rewards[k]) > tol for k in a.sub_rewards))
        for a, b in zip(reference, episodes)
    )


def row_from_episodes(method: str, prioritized: str | None, episodes: Sequence, reward_weights=None) -> TableRow:
    """Average :class:`~pbrl.evaluation.rollout.EpisodeResult` (anything with ``metrics`` / ``sub_rewards``)."""
    if not episodes:
        raise ValueError(f"no episodes for {method!r} ({prioritized or 'uniform'})")
    mean = lambda key: {k: sum(getattr(e, key)[k] for e in episodes) / len(episodes) for k in getattr(episodes[0], key)}  # noqa: E731
    return TableRow(method, prioritized, mean("metrics"), mean("sub_rewards"), len(episodes), reward_weights)


def promptability(rows: Sequence[TableRow], objectives: Sequence[str]) -> dict[str, tuple[int, int]]:
    """``{method: (score, out_of)}`` over the methods that have prioritised rows.

    ``out_of`` counts the objectives the method has a prioritised row for; a point is scored when that
    row's sub-reward of its objective is strictly above every other row of the same method.
    """
    out: dict[str, tuple[int, int]] = {}
    for method in dict.fromkeys(r.method for r in rows):
        mine = [r for r in rows if r.method == method]
        score = total = 0
        for obj in objectives:
            prio = [r for r in mine if r.prioritized == obj]
            if not prio:
                continue
            total += 1
            others = [r.sub_rewards[obj] for r in mine if r is not prio[0]]
            score += int(all(prio[0].sub_rewards[obj] > v for v in others))
        if total:
            out[method] = (score, total)
    return out


def _column(episodes: Sequence, objective: str) -> torch.Tensor:
    """float64 [n]: each episode's summed sub-reward of ``objective``."""
    return torch.tensor([x.sub_rewards[objective] for x in episodes], dtype=torch.float64)


def promptability_margins(rows: Sequence[tuple[str | None, Sequence]]) -> dict[str, dict]:
    """How far each prioritised row leads (or trails) in its own objective, beyond the noise.

    ``rows``: one method's ``(prioritized, episodes)`` in table order, every row the same episodes in
    the same order (one table: same houses, starts and action noise). For the row prioritising k, the
    rival is the other row with the highest mean of sub-reward k; the margin is the mean of the
    per-episode differences (row k's episode e minus the rival's episode e) and ``se`` its standard
    error (sample std / √n; 0 for one episode). A promptability point with ``value`` under ~2 ``se``
    is a ranking of noise. Returns ``{objective: {"value", "se", "rival"}}`` (rival: its objective,
    or None for the uniform row)."""
    out: dict[str, dict] = {}
    for prio, episodes in rows:
        if prio is None or len(rows) < 2:
            continue
        n = len(episodes)
        if any(len(e) != n for _, e in rows):
            raise ValueError(f"rows of one table must have the same episodes ({n} in the {prio} row)")
        column = {p: _column(e, prio) for p, e in rows}
        rival = max((p for p, _ in rows if p != prio), key=lambda p: float(column[p].mean()))
        diff = column[prio] - column[rival]
        se = float(diff.std(unbiased=True) / n**0.5) if n > 1 else 0.0
        out[prio] = {"value": float(diff.mean()), "se": se, "rival": rival}
    return out


def margin_gaps(
    reference: Sequence[tuple[str | None, Sequence]], other: Sequence[tuple[str | None, Sequence]]
) -> dict[str, dict]:
    """How far each prioritised row's margin in table ``other`` is from its margin in ``reference``,
    on the same episodes: e.g. a SAPIEN replay of a grid table, where most episodes come out step for
    step the same and a promptability point can flip on a margin that is noise in both tables.

    Both arguments as :func:`promptability_margins`' ``rows``, with the same rows and the same episodes
    in the same order. For the row prioritising k and the reference's rival r, per episode e the gap is
    ``(other_k,e − other_r,e) − (reference_k,e − reference_r,e)``. Returns ``{objective: {"reference",
    "other", "gap", "se", "rival"}}``: both margins against that rival, the mean gap and its standard
    error (a gap within ~2 ``se`` of 0: the two tables rank the row alike, up to noise)."""
    ref_margins = promptability_margins(reference)
    theirs = dict(other)
    out: dict[str, dict] = {}
    for prio, episodes in reference:
        if prio not in ref_margins:
            continue
        if prio not in theirs or len(theirs[prio]) != len(episodes):
            raise ValueError(f"the {prio} row must have the same {len(episodes)} episodes in both tables")
        rival, ref_rows = ref_margins[prio]["rival"], dict(reference)
        mine = _column(theirs[prio], prio) - _column(theirs[rival], prio)
        ref = _column(ref_rows[prio], prio) - _column(ref_rows[rival], prio)
        gap = mine - ref
        n = len(gap)
        se = float(gap.std(unbiased=True) / n**0.5) if n > 1 else 0.0
        out[prio] = {
            "reference": float(ref.mean()),
            "other": float(mine.mean()),
            "gap": float(gap.mean()),
            "se": se,
            "rival": rival,
        }
    return out


@dataclass
class EvalTable:
    """The table: rows, normalised sub-rewards, per-column best rows, promptability per method."""

    task: str
    objectives: tuple[str, ...]
    rows: list[TableRow]
    normalized: torch.Tensor  # [R, K] z-normalised sub-rewards
    best: dict[str, list[int]] = field(default_factory=dict)  # column key -> rows holding the best value
    promptability: dict[str, tuple[int, int]] = field(default_factory=dict)
    nu: float | None = None

    @property
    def metric_columns(self) -> tuple:
        return METRIC_COLUMNS[self.task]

    def _cell(self, i: int, key: str, value: float, bold: str = "**") -> str:
        s = f"{value:.3f}"
        return f"{bold}{s}{bold}" if i in self.best.get(key, ()) else s

    def to_markdown(self) -> str:
        head = ["", "Method", "Prioritized Objective"]
        head += [f"{title} {'↑' if sign > 0 else '↓'}" for _, title, sign in self.metric_columns]
        head += [f"{OBJECTIVE_TITLES.get(o, o)} ↑" for o in self.objectives]
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
        for i, r in enumerate(self.rows):
            cells = [
                _row_letter(i),
                r.method,
                OBJECTIVE_TITLES.get(r.prioritized, r.prioritized) if r.prioritized else "-",
            ]
            cells += [self._cell(i, key, r.metrics[key]) for key, _, _ in self.metric_columns]
            cells += [self._cell(i, o, float(self.normalized[i, k])) for k, o in enumerate(self.objectives)]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        lines.append(
            "Sub-rewards: per-episode sums, averaged over episodes, z-normalised per objective across all "
            "rows; **bold**: best in the column." + (f" ν = {self.nu:g}." if self.nu is not None else "")
        )
        if self.promptability:
            lines.append(
                "Promptability (objectives whose prioritised row is that method's best in its sub-reward): "
                + ", ".join(f"{m} {s}/{n}" for m, (s, n) in self.promptability.items())
            )
        title = lambda o: OBJECTIVE_TITLES.get(o, o) if o else "uniform"  # noqa: E731
        lines += self._per_method_lines(
            "changed",
            lambda r: f"{title(r.prioritized)} {r.changed}/{r.episodes}",
            "Episodes the prompt changed ({}; against the uniform row's same episode and action noise): ",
        )
        lines += self._per_method_lines(
            "margin",
            lambda r: (
                f"{title(r.prioritized)} {r.margin['value']:+.3f} ± {r.margin['se']:.3f} (vs {title(r.margin['rival'])})"
            ),
            "Lead of each prioritised row in its objective over the best other row ({}; raw sums, paired by "
            "episode, ± one standard error): ",
        )
        return "\n".join(lines) + "\n"

    def _per_method_lines(self, attr: str, cell, head: str) -> list[str]:
        """One line per method whose rows carry ``attr``: ``head`` (with the method's name) and ``cell(row)``
        for each of its rows that has it."""
        out = []
        for method in dict.fromkeys(r.method for r in self.rows if getattr(r, attr) is not None):
            cells = [cell(r) for r in self.rows if r.method == method and getattr(r, attr) is not None]
            out.append(head.format(method) + ", ".join(cells))
        return out

    def to_csv(self) -> str:
        """One line per row: metrics, normalised and raw sub-rewards, and the columns where the row is best."""
        buf = io.StringIO()
        w = csv.writer(buf)
        metric_keys = [key for key, _, _ in self.metric_columns]
        w.writerow(
            [
                "row",
                "method",
                "prioritized",
                "episodes",
                *metric_keys,
                *self.objectives,
                *[f"{o}_raw" for o in self.objectives],
                "reward_weights",
                "best",
            ]
        )
        for i, r in enumerate(self.rows):
            best = [key for key, idx in self.best.items() if i in idx]
            w.writerow(
                [
                    _row_letter(i),
                    r.method,
                    r.prioritized or "",
                    r.episodes,
                    *[f"{r.metrics[k]:.6g}" for k in metric_keys],
                    *[f"{float(self.normalized[i, k]):.6g}" for k in range(len(self.objectives))],
                    *[f"{r.sub_rewards[o]:.6g}" for o in self.objectives],
                    " ".join(f"{x:.4g}" for x in r.reward_weights or []),
                    ";".join(best),
                ]
            )
        return buf.getvalue()


def _row_letter(i: int) -> str:
    return chr(ord("a") + i) if i < 26 else f"r{i}"


def build_table(rows: Sequence[TableRow], task: str, objectives: Sequence[str], nu: float | None = None) -> EvalTable:
    """Normalise, mark the per-column best, score promptability."""
    if task not in METRIC_COLUMNS:
        raise ValueError(f"unknown task {task!r}; known: {sorted(METRIC_COLUMNS)}")
    if not rows:
        raise ValueError("the table has no rows")
    objectives = tuple(objectives)
    for r in rows:
        missing = [o for o in objectives if o not in r.sub_rewards] + [
            k for k, _, _ in METRIC_COLUMNS[task] if k not in r.metrics
        ]
        if missing:
            raise ValueError(f"row {r.method!r} ({r.prioritized or 'uniform'}) lacks {missing}")
        if r.prioritized is not None and r.prioritized not in objectives:
            raise ValueError(
                f"row {r.method!r} prioritises unknown objective {r.prioritized!r}; objectives: {', '.join(objectives)}"
            )
    raw = torch.tensor([[r.sub_rewards[o] for o in objectives] for r in rows], dtype=torch.float64)
    normalized = z_normalize(raw)
    best: dict[str, list[int]] = {}
    for key, _, sign in METRIC_COLUMNS[task]:
        col = torch.tensor([r.metrics[key] for r in rows], dtype=torch.float64) * sign
        best[key] = _argmax_all(col)
    for k, o in enumerate(objectives):
        best[o] = _argmax_all(normalized[:, k])
    return EvalTable(task, objectives, list(rows), normalized, best, promptability(rows, objectives), nu)


def _argmax_all(col: torch.Tensor) -> list[int]:
    return (col >= col.max() - 1e-9).nonzero().flatten().tolist()
