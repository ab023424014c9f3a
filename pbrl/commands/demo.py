"""``pbrl demo``: the whole idea on one machine, stage by stage (each is also its own command).

1. train   ``pbrl train experiment=cpu_quick`` — reused when its checkpoint is complete, resumed when not;
           with ``train.distill.<task>`` (ObjectNav's default) then a specialist fine-tuned from it at
           one objective's prompt and the student fine-tuned from it with teachers (:func:`train_runs`),
           which every later stage uses;
2. eval    ``pbrl eval`` — the paper's K+1 table (uniform w and each objective prioritised ν×) and the
           weight sweep (Spearman ρ per objective), in the backend the policy trained in;
   transfer the same table in the SAPIEN env (rendered camera, segmentation visibility) for a policy
           trained on the grid backend, with Fig. 4b's paths and agent-view videos;
3. record  ``pbrl record`` — episodes under Dirichlet-drawn w written to MCAP;
4. infer   ``pbrl infer method=group`` — a simulated user (one of the paper's scenarios) labels group
           comparisons of the trained policy's trajectories; Algorithm 1 recovers its w;
5. infer   ``pbrl infer method=language`` — the same scenario's instruction, offline language backend.

Each stage's config is composed from its command's config file with the stage's overrides
(:func:`pbrl.commands.common.load_config`) and the stage runs as a Python call (``run`` of
:mod:`pbrl.commands.train` / ``eval`` / ``record`` / ``infer``). Everything lands in ``out_dir``; the
summary printed at the end says where.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig

from pbrl.commands import common
from pbrl.training.checkpoint import LAST

STAGES = ("train", "eval", "transfer", "record", "infer group", "infer language")


class _Stages:
    """Prints each stage's line and keeps the wall seconds per line (summary.json ``seconds``)."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self._label, self._t0 = None, time.perf_counter()

    def __call__(self, i: int | None, name: str | None, what: str = "") -> None:
        """Start stage ``name`` (None: stop the clock), ending the one before."""
        now = time.perf_counter()
        if self._label is not None:
            self.seconds[self._label] = round(self.seconds.get(self._label, 0.0) + now - self._t0, 1)
        self._label, self._t0 = name, now
        if name is not None:
            print(f"\n[{i}/{len(STAGES)}] {name}: {what}", flush=True)


def _compose(name: str, overrides: list) -> dict:
    """A stage's config: ``pbrl/configs/<name>.yaml`` with ``overrides``, as plain dicts."""
    return common.to_plain(common.load_config(name, [str(o) for o in overrides]))


def _scenario(c: dict):
    from pbrl.preferences.scenarios import load_scenarios

    task = str(c["env"]["task"])
    scenarios = {s.key: s for s in load_scenarios(task)}
    key = c["scenario"] or next(iter(scenarios))
    if key not in scenarios:
        raise ValueError(f"unknown scenario {key!r} for {task}; choose one of {sorted(scenarios)}")
    return scenarios[key]


def check(c: dict) -> None:
    """The scenario, the output folder, every training run's config and the later stages' overrides,
    before training starts."""
    from pbrl.commands.train import parallel_runs
    from pbrl.configs.checks import check_writable
    from pbrl.training.config import check_train_config

    _scenario(c)
    check_writable(c["out_dir"], "out_dir", directory=True)
    parallel_runs(c["train"].get("parallel", 1))
    for _name, _run_dir, cfg in train_runs(c, str(c["env"]["task"]), int(c["seed"]), Path(c["out_dir"])):
        check_train_config(cfg)
    # the later stages' own overrides, composed now: a typo there stops the demo before any training
    for stage, name in (("eval", "eval"), ("transfer", "eval"), ("record", "record"), ("infer", "infer")):
        _compose(name, list(c[stage].get("overrides") or []))


def train_runs(c: dict, task: str, seed: int, out: Path) -> list[tuple[str, Path, dict]]:
    """The demo's training runs in order, as (name, run dir, composed train config).

    Without ``train.distill.<task>``: the one run of ``train.experiment``. With it (per-prompt
    distillation, docs/training.md): that run, then for each objective of ``specialists`` a copy of it
    fine-tuned at the K+1 table's prompt for that objective (``init_from``, fixed ``w``; its own overrides
    come last, so they may set its ``collector.total_frames`` instead of ``frames``), for each objective
    of ``then`` that specialist fine-tuned once more from its own checkpoint (its overrides, then
    these: e.g. a stronger prompt; this copy teaches instead, session 35), then the
    student — the first run fine-tuned with those specialists (and itself, for ``base_teaches``) as
    ``algo.teachers``, and the first run as ``algo.teacher_base`` (read only where the student's overrides
    set ``algo.teacher_guide``). Every config is composed here, so a bad key is refused before any run starts."""
    from pbrl.commands import train as train_command
    from pbrl.evaluation.evaluate import task_objectives
    from pbrl.evaluation.table import default_nu
    from pbrl.training.config import check_train_config, spiked_weights

    common_overrides = [f"experiment={c['train']['experiment']}", f"task={task}", f"seed={seed}"]
    base_dir = out / "train"
    base = train_command.compose([*common_overrides, *c["train"]["overrides"]], base_dir)
    runs = [("train", base_dir, base)]
    plan = (c["train"].get("distill") or {}).get(task)
    if not plan:
        return runs
    unknown = set(plan) - {"frames", "fine_tune", "specialists", "then", "base_teaches", "student"}
    if unknown:
        raise ValueError(f"train.distill.{task}: unknown entries {sorted(unknown)}")
    objectives = list(task_objectives(task, base["env"]))
    base_ckpt = base_dir / "checkpoints" / LAST
    tune = [
        *common_overrides,
        *c["train"]["overrides"],
        f"init_from={base_ckpt}",
        f"collector.total_frames={int(plan['frames'])}",
        *plan.get("fine_tune", []),
    ]
    nu = default_nu(task, base["env"]["house"].get("preset"))

    def objective(entry: str, name: str) -> str:
        if name not in objectives:
            raise ValueError(f"train.distill.{task}.{entry}: {name!r} is not an objective of {task} ({objectives})")
        return name

    teachers, own = {}, {}  # own: each specialist's overrides (its fixed w, then its plan's)
    for name, extra in (plan.get("specialists") or {}).items():
        objective("specialists", name)
        w = spiked_weights(len(objectives), objectives.index(name), nu)
        run_dir = out / f"train_{name}"
        fixed = ["env.reward_weights.mode=fixed", "env.reward_weights.weights=[" + ",".join(map(str, w)) + "]"]
        own[name] = [*fixed, *extra]
        runs.append((f"specialist {name}", run_dir, train_command.compose([*tune, *own[name]], run_dir)))
        teachers[name] = run_dir / "checkpoints" / LAST
    for name, extra in (plan.get("then") or {}).items():  # a specialist fine-tuned once more, from itself:
        if name not in own:  # its overrides, then these (e.g. a stronger prompt); it teaches instead
            raise ValueError(f"train.distill.{task}.then: {name!r} is not one of the specialists ({sorted(own)})")
        run_dir = out / f"train_{name}_then"
        again = [*tune, *own[name], f"init_from={teachers[name]}", *extra]
        runs.append((f"specialist {name} (then)", run_dir, train_command.compose(again, run_dir)))
        teachers[name] = run_dir / "checkpoints" / LAST
    for name in plan.get("base_teaches") or []:
        teachers[objective("base_teaches", name)] = base_ckpt
    run_dir = out / "train_student"
    taught = [f"+algo.teachers.{name}={path}" for name, path in teachers.items()]
    taught.append(f"algo.teacher_base={base_ckpt}")  # the reference of algo.teacher_guide: the run it starts from
    runs.append(("student", run_dir, train_command.compose([*tune, *taught, *plan.get("student", [])], run_dir)))
    for _, _, cfg in runs[1:]:  # a bad value in a later run's overrides is refused before the first run trains
        check_train_config(copy.deepcopy(cfg))  # (a copy: the check normalises some values in place)
    return runs


def _train_groups(runs: list) -> list[list]:
    """``train_runs`` in the order they must run: the first run, the specialists (fine-tuned from it, each
    independent of the others, so ``train.parallel`` may train them side by side; a ``then`` run comes
    after its specialist, see :func:`_chains`), the student."""
    specialists = [r for r in runs if r[0].startswith("specialist ")]
    rest = [r for r in runs if not r[0].startswith("specialist ")]
    return [g for g in ([rest[0]], specialists, rest[1:]) if g]


def _chains(group: list) -> list[list[tuple[str, dict]]]:
    """A group's runs as chains for ``run_side_by_side``: a run that starts from another run of the group
    (its ``init_from`` is that run's checkpoint, as a ``then`` run's) goes after it in the same chain (one
    lane trains them in order); every other run starts a chain of its own."""
    chain_of: dict[str, list] = {}  # a run's checkpoint -> the chain it is in
    chains = []
    for name, run_dir, cfg in group:
        chain = chain_of.get(str(cfg.get("init_from")))
        if chain is None:
            chain = []
            chains.append(chain)
        chain.append((name, cfg))
        chain_of[str(run_dir / "checkpoints" / LAST)] = chain
    return chains


def _run_what(cfg: dict) -> str:
    """What a training run is, in a few words, for the stage line."""
    what = f"{cfg['collector']['total_frames']} frames"
    stop = cfg["collector"].get("stop_when")
    if stop:
        what += f" or until {stop['metric']} >= {stop['at_least']}"
    if cfg.get("init_from"):
        what += f", from {cfg['init_from']}"
    rw = cfg["env"].get("reward_weights") or {}
    if rw.get("mode") == "fixed":
        what += ", w = [" + ", ".join(f"{x:.3f}" for x in rw["weights"]) + "]"
    if cfg["algo"].get("teachers"):
        what += ", teachers " + ", ".join(cfg["algo"]["teachers"])
    return what


def run_pipeline(c: dict) -> dict:
    """All stages on the plain demo config ``c`` (``pbrl/configs/demo.yaml``); returns the summary."""
    from pbrl.commands import eval as eval_command
    from pbrl.commands import infer as infer_command
    from pbrl.commands import record as record_command
    from pbrl.commands import train as train_command
    from pbrl.training.checkpoint import load_checkpoint

    _stage = _Stages()
    out = Path(c["out_dir"])
    task, seed = str(c["env"]["task"]), int(c["seed"])
    scenario = _scenario(c)
    key = scenario.key

    # 1. train (or reuse / resume), then the distillation runs where the pipeline has them for this task
    runs = train_runs(c, task, seed, out)
    parallel = train_command.parallel_runs(c["train"].get("parallel", 1))
    for group in _train_groups(runs):
        side_by_side = parallel > 1 and len(group) > 1
        if side_by_side:
            _stage(
                1, "train (specialists)", f"{len(group)} runs, {min(parallel, len(group))} at a time (train.parallel)"
            )
        for name, run_dir, cfg in group:
            ckpt = run_dir / "checkpoints" / LAST
            what = f"{_run_what(cfg)} → {run_dir}" + (
                " (resuming / reusing the checkpoint there)" if ckpt.exists() else ""
            )
            if ckpt.exists():
                cfg["resume"] = True
            if side_by_side:
                print(f"  {name}: {what}", flush=True)
                continue
            _stage(1, "train" if name == "train" else f"train ({name})", what)
            train_command.run(cfg)
        if side_by_side:
            train_command.run_side_by_side(_chains(group), parallel)
    run_dir = runs[-1][1]  # the policy every later stage uses: the student where there is one
    ckpt = run_dir / "checkpoints" / LAST
    trained = load_checkpoint(ckpt, mmap=True)  # its config
    env_cfg = trained["config"]["env"]
    max_steps = int(env_cfg["max_steps"])
    preset = env_cfg["house"]["preset"]
    stage_common = [f"checkpoint={ckpt}", f"env.max_steps={max_steps}", f"env.house.preset={preset}", f"seed={seed}"]
    # 2. the K+1 prioritisation table (+ Fig. 4b pictures)
    backend = env_cfg.get("backend") or "sapien"
    _stage(
        2, "eval", f"{c['eval']['episodes']} episodes × (K+1) weight configurations on validation houses ({backend})"
    )
    plots = "[" + ",".join(c["eval"]["plots"]) + "]"
    ev = eval_command.run(
        _compose(
            "eval",
            [
                *stage_common,
                f"episodes={c['eval']['episodes']}",
                f"out_dir={out / 'eval'}",
                f"plots={plots}",
                *c["eval"]["overrides"],
            ],
        )
    )

    # 2b. the grid-trained policy in the rendered env
    transfer = None
    if backend == "grid":
        _stage(
            3,
            "transfer",
            f"{c['transfer']['episodes']} episodes × (K+1) in the SAPIEN env (rgb+state, "
            "segmentation visibility), the grid table's episodes replayed, + Fig. 4b paths",
        )
        tplots = "[" + ",".join(c["transfer"]["plots"]) + "]"
        transfer = eval_command.run(
            _compose(
                "eval",
                [
                    *stage_common,
                    "env.backend=sapien",
                    f"episodes={c['transfer']['episodes']}",
                    f"replay={out / 'eval' / 'episodes.jsonl'}",  # the same houses, starts and goals as stage 2
                    f"out_dir={out / 'eval_sapien'}",
                    f"plots={tplots}",
                    *c["transfer"]["overrides"],
                ],
            )
        )
    else:
        _stage(3, "transfer", "skipped: the policy trained in the SAPIEN env (stage 2 is already rendered)")

    # 3. MCAP dataset
    _stage(4, "record", f"{c['record']['episodes']} episodes under Dirichlet-drawn w → MCAP")
    rec = record_command.run(
        _compose(
            "record",
            [
                *stage_common,
                f"episodes={c['record']['episodes']}",
                f"out={out / 'record' / 'episodes.mcap'}",
                "overwrite=true",
                *c["record"]["overrides"],
            ],
        )
    )

    # 4-5. weight inference for the scenario's simulated user
    _stage(
        5, "infer group", f"scenario {key!r}: {c['infer']['queries']} group comparisons (M={c['infer']['group_size']})"
    )
    group = infer_command.run(
        _compose(
            "infer",
            [
                "method=group",
                f"task={task}",
                f"checkpoint={ckpt}",
                f"scenario={key}",
                f"seed={seed}",
                f"comparisons.num_queries={c['infer']['queries']}",
                f"comparisons.group_size={c['infer']['group_size']}",
                f"comparisons.episode_steps={max_steps}",
                f"comparisons.pool_size={'null' if c['infer']['pool_size'] is None else c['infer']['pool_size']}",
                f"comparisons.active={bool(c['infer'].get('active', False))}",
                f"out={out / 'infer' / 'group.json'}",
                "overwrite=true",
                *c["infer"]["overrides"],
            ],
        )
    )
    language = None
    if scenario.instruction:
        _stage(6, "infer language", f"offline backend on the scenario's instruction: {scenario.instruction!r}")
        lang_cfg = _compose(
            "infer",
            [
                "method=language",
                f"task={task}",
                f"scenario={key}",
                f"seed={seed}",
                "language.backend=offline",
                f"out={out / 'infer' / 'language.json'}",
                "overwrite=true",
            ],
        )
        lang_cfg["instruction"] = scenario.instruction  # set after composing: free text needs no override quoting
        language = infer_command.run(lang_cfg)
    else:  # the paper gives FleeNav scenarios weights, not instructions
        _stage(6, "infer language", f"skipped: scenario {key!r} of {task} has no instruction")

    _stage(None, None)
    summary = {
        "seconds": {**_stage.seconds, "total": round(sum(_stage.seconds.values()), 1)},
        "table": ev.get("files", {}).get("table_md") if isinstance(ev, dict) else None,
        "promptability": ev.get("promptability") if isinstance(ev, dict) else None,
        "success": _successes(ev),
        "spearman": ev.get("spearman") if isinstance(ev, dict) else None,
        "effect_size": ev.get("effect_size") if isinstance(ev, dict) else None,
        "slope": ev.get("slope") if isinstance(ev, dict) else None,
        "transfer": None
        if transfer is None
        else {
            "table": transfer["files"].get("table_md"),
            "promptability": transfer["promptability"],
            "success": _successes(transfer),
            **_transfer_pairing(out / "eval" / "episodes.jsonl", out / "eval_sapien" / "episodes.jsonl"),
        },
        "scenario": key,
        "expert_weights": scenario.expert_weights.tolist(),
        "inferred": {
            "group": {"w": group["w"], "cosine": group["metadata"]["scenario"]["cosine_similarity"]},
            **(
                {"language": {"w": language["w"], "cosine": language["metadata"]["scenario"]["cosine_similarity"]}}
                if language is not None
                else {}
            ),
        },
        "outputs": {
            **{("train" if name == "train" else f"train {name}"): str(d) for name, d, _ in runs},
            "checkpoint": str(ckpt),
            "eval": str(out / "eval"),
            **({"eval_sapien": str(out / "eval_sapien")} if transfer is not None else {}),
            "mcap": rec.get("out"),
            "weights": str(out / "infer"),
        },
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    _print_summary(out, ev, summary, scenario)
    return summary


def _successes(ev) -> dict | None:
    """Success per row of a table: ``{"uniform": s, "<objective>": s, ...}``."""
    if not isinstance(ev, dict) or not ev.get("rows"):
        return None
    return {
        r["prioritized"] or "uniform": round(float(r["metrics"].get("success", float("nan"))), 3) for r in ev["rows"]
    }


def _print_summary(out: Path, ev, summary: dict, scenario) -> None:
    table = Path(summary["table"]) if summary["table"] else None
    print("\n=== pbrl demo: done ===")
    if table is not None and table.exists():
        print(table.read_text())
    if summary.get("spearman"):
        print(
            "weight sweep, Spearman rho (w_k vs objective k's return): "
            + ", ".join(f"{k} {v:+.2f}" for k, v in summary["spearman"].items())
        )
    if summary.get("effect_size"):
        print(
            "weight sweep, effect size d (objective k's return at the highest vs lowest w_k, in per-episode stds): "
            + ", ".join(f"{k} {v:+.2f}" for k, v in summary["effect_size"].items())
        )
    if summary.get("slope"):
        print(
            "weight sweep, slope (objective k's return per unit of w_k, each episode's fit, mean ± s.e.): "
            + ", ".join(f"{k} {v['value']:+.3f} ± {v['se']:.3f}" for k, v in summary["slope"].items())
        )
    t = summary.get("transfer")
    if t:
        tt = Path(t["table"]) if t.get("table") else None
        print("\nthe same policy in the SAPIEN env (rendered, segmentation visibility):")
        if tt is not None and tt.exists():
            print(tt.read_text())
        same = t.get("same_episodes")
        if same:
            print(
                f"{same['same']} of {same['of']} SAPIEN episodes are the grid's step for step (same length and "
                "summed sub-rewards; the rest differ where segmentation and geometric visibility do)"
            )
        grid_same = t.get("grid_promptability_same_episodes")
        if grid_same:
            print(
                "promptability on these episodes: SAPIEN "
                + ", ".join(f"{m} {v}" for m, v in t["promptability"].items())
                + "; the grid table's same episodes "
                + ", ".join(f"{m} {v}" for m, v in grid_same.items())
            )
        for method, gaps in (t.get("lead_gaps") or {}).items():
            if not gaps:
                continue
            within = sum(abs(v["gap"]) <= 2 * v["se"] for v in gaps.values())
            print(
                f"{method}: each row's lead in SAPIEN minus its lead in the grid on these episodes (same rival), "
                + ", ".join(f"{k} {v['gap']:+.3f} ± {v['se']:.3f}" for k, v in gaps.items())
                + f"; {within} of {len(gaps)} within 2 standard errors of 0"
            )
    names = ", ".join(scenario.objectives)
    fmt = lambda w: "[" + ", ".join(f"{x:.2f}" for x in w) + "]"  # noqa: E731
    print(f"scenario {summary['scenario']!r} — weights over ({names}):")
    print(f"  expert (simulated user) {fmt(summary['expert_weights'])}")
    for method, r in summary["inferred"].items():
        print(f"  {method:<24}{fmt(r['w'])}  cosine similarity {r['cosine']:.3f}")
    sec = summary.get("seconds") or {}
    if sec:
        print("wall time: " + ", ".join(f"{k} {v:.0f} s" for k, v in sec.items()))
    print("written:")
    width = max(len(k) for k in [*summary["outputs"], "summary"])
    for k, v in [*summary["outputs"].items(), ("summary", out / "summary.json")]:
        print(f"  {k:<{width}} {v}")


def _transfer_pairing(grid: Path, sapien: Path) -> dict:
    """The transfer table against the grid table's same episodes (the replay gives both the same house,
    start, goal and action noise, and the grid table may hold more episodes than the transfer replays):
    ``same_episodes``, how many episodes are the grid's step for step, row by row; and
    ``grid_promptability_same_episodes``, the grid table's promptability on only those episodes (what
    the transfer's promptability compares with like for like); and ``lead_gaps``, per objective the
    transfer's margin minus the grid's on those episodes against the grid's rival row, with its standard
    error (``margin_gaps``: whether a promptability point that differs is more than noise)."""
    from types import SimpleNamespace

    from pbrl.evaluation.table import changed_episodes, margin_gaps, promptability, row_from_episodes

    def rows(path: Path) -> dict:
        out: dict = {}
        for line in path.read_text().splitlines():
            e = json.loads(line)
            out.setdefault((e["method"], e["prioritized"]), []).append(SimpleNamespace(**e))
        return out

    g, s = rows(grid), rows(sapien)
    same = total = 0
    paired = []
    for key, episodes in s.items():
        if key in g and len(g[key]) >= len(episodes):
            total += len(episodes)
            same += len(episodes) - changed_episodes(g[key][: len(episodes)], episodes, tol=1e-4)
            paired.append(row_from_episodes(key[0], key[1], g[key][: len(episodes)]))
    objectives = list(dict.fromkeys(r.prioritized for r in paired if r.prioritized is not None))
    score = promptability(paired, objectives)
    gaps = {}
    for method in dict.fromkeys(m for m, _ in s):
        keys = [k for k in s if k[0] == method and k in g and len(g[k]) >= len(s[k])]
        reference = [(k[1], g[k][: len(s[k])]) for k in keys]
        gaps[method] = margin_gaps(reference, [(k[1], s[k]) for k in keys])
    return {
        "same_episodes": {"same": same, "of": total},
        "grid_promptability_same_episodes": {m: f"{a}/{b}" for m, (a, b) in score.items()},
        "lead_gaps": gaps,
    }


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="demo")
def app(cfg: DictConfig) -> None:
    common.print_result(run_pipeline(common.start(cfg)))


def main(argv: list[str]) -> int:
    return common.run_app(app, "demo", argv)
