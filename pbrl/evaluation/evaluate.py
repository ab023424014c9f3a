"""``pbrl eval``: the paper's K+1 prioritisation table for one or more policies, and its plots.

Every method runs the same episode seeds of the validation split under each of its weight
configurations (:mod:`pbrl.evaluation.rollout`); rows are averaged and the table is built by
:mod:`pbrl.evaluation.table`. Methods:

* ours — ``checkpoint=PATH`` (a list gives one K+1 block per checkpoint), or without a checkpoint
  ``policy=random`` (TorchRL's ``RandomPolicy``), ``policy=scripted`` (the privileged greedy agent) or
  ``policy=untrained`` (a randomly initialised actor-critic): K+1 rows.
* ``baselines.embclip=PATH``: EmbCLIP, one row, under its own training weights (it has no weight input).
* ``baselines.prioritized=[PATH, ...]``: Prioritized EmbCLIP, one checkpoint per objective, one row each.

``plots=[sweep,pareto,paths]`` adds the figures of :mod:`pbrl.evaluation.plots` for the first method.
Writes ``table.md``, ``table.csv`` and ``episodes.jsonl`` (one line per episode) to ``out_dir``.
"""

from __future__ import annotations

import functools
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from pbrl.configs import to_plain
from pbrl.evaluation.rollout import EpisodeResult, EpisodeRunner, RandomPolicy, ScriptedPolicy, reset_options
from pbrl.evaluation.table import (
    EvalTable,
    TableRow,
    build_table,
    changed_episodes,
    default_nu,
    prioritized_weights,
    promptability_margins,
    row_from_episodes,
)

log = logging.getLogger(__name__)

POLICIES = ("ours", "random", "scripted", "untrained")
PLOTS = ("sweep", "pareto", "paths")


@dataclass
class Method:
    """A policy in its env, and the weight configurations (rows) it is evaluated under."""

    name: str
    runner: EpisodeRunner
    rows: list[tuple[str | None, list[float]]]
    checkpoint: dict | None = None  # {"path", "sha256", "step"} of a loaded checkpoint
    row_runners: list[EpisodeRunner] | None = None  # one per row (Prioritized EmbCLIP: one checkpoint each)

    def runner_for(self, i: int) -> EpisodeRunner:
        return self.row_runners[i] if self.row_runners is not None else self.runner


class EnvPool:
    """The envs of one table: checkpoints whose eval env config and recurrent state agree share one
    (Prioritized EmbCLIP's K policies would otherwise hold K copies of the simulator).

    ``workers > 1``: each env is a TorchRL ``ParallelEnv`` of that many processes (the CPU backend holds
    one env per process), with ``InitTracker`` and the recurrent primer in the parent.
    """

    def __init__(self, overrides: dict, workers: int = 1, num_envs: int | None = None, episodes: int = 1):
        self.overrides = overrides
        self.workers = workers
        self.num_envs, self.episodes = num_envs, episodes
        self.envs: dict[str, Any] = {}

    def for_checkpoint(self, bundle):
        env_cfg = eval_env_config(bundle.env_config(**self.overrides), self.num_envs, self.episodes)
        key = json.dumps([env_cfg, bundle.actor_critic.config["recurrent"]], sort_keys=True, default=str)
        if key not in self.envs:
            from pbrl.training.env_factory import with_recurrent_state

            self.envs[key] = with_recurrent_state(self.plain(env_cfg), bundle.actor_critic.recurrent_state_primer())
        return self.envs[key]

    def plain(self, env_cfg: dict):
        """``make_env(env_cfg)``, in ``workers`` processes when there are several."""
        from pbrl.envs.torchrl_env import make_env

        if self.workers > 1:
            from torchrl.envs import EnvCreator, ParallelEnv

            env = ParallelEnv(self.workers, EnvCreator(functools.partial(make_env, env_cfg)))
        else:
            env = make_env(env_cfg)
        self.envs[str(id(env))] = env
        return env

    def close(self) -> None:
        for env in self.envs.values():
            env.close(raise_if_closed=False)


# ----------------------------------------------------------------------------- config
def _as_list(x) -> list:
    if x is None:
        return []
    return list(x) if isinstance(x, (list, tuple)) else [x]


def load_checkpoint_policy(path: str, task: str | None):
    """``load_policy(path)``, with a clear error for a missing file or a policy of another task."""
    from pbrl.training.checkpoint import load_policy, software_differences

    if not Path(path).exists():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    bundle = load_policy(path)
    changed = software_differences(bundle.software)
    if changed:  # not an error: the policy runs, but its episodes may differ in the last bits
        log.warning("checkpoint %s was trained under other software (%s)", path, "; ".join(changed))
    if task is not None and bundle.task != task:
        raise ValueError(
            f"checkpoint {path} is a {bundle.task} policy (objectives {', '.join(bundle.objectives)}), "
            f"but this evaluation is task={task}; pass task={bundle.task} or a {task} checkpoint"
        )
    return bundle


def env_overrides(e: dict) -> dict:
    """What ``pbrl eval`` and ``pbrl record`` change in a checkpoint's env config (``e``: the command's
    ``env`` section): the houses, episode length, the backend; no w (the runner fixes it per episode).
    The batch size is the caller's (:func:`eval_env_config`)."""
    out = {
        "house": {k: v for k, v in e["house"].items() if v is not None},
        "max_steps": int(e["max_steps"]),
        "reward_weights": {"mode": "none"},
        "seed": None,
    }
    if e.get("backend") is not None:
        out["backend"] = e["backend"]
    return out


def configured_env(e: dict, task: str) -> dict:
    """The env of a command's ``env`` section as it stands (no checkpoint to take one from): null entries
    dropped, ``task`` set, no w."""
    env_cfg = {k: v for k, v in e.items() if v is not None}
    env_cfg.update(task=task, reward_weights={"mode": "none"}, house=env_overrides(e)["house"])
    return env_cfg


def eval_env_config(env_cfg: dict, num_envs: int | None, episodes: int = 1) -> dict:
    """A checkpoint's env config made runnable on the requested backend.

    A policy trained on the grid backend (``obs_mode: state``) runs in the SAPIEN env as
    ``rgb+state``: the same state observation, with visibility from the segmentation image and a
    camera image for videos (the policy reads only ``state``). ``num_envs`` None (auto): all
    ``episodes`` in one batch on the grid backend (at most 256), one env on SAPIEN's CPU backend.
    """
    cfg = dict(env_cfg)
    backend = cfg.get("backend") or "sapien"
    house = dict(cfg.get("house") or {})
    if backend == "sapien":
        house.pop("pool", None)
        if cfg.get("obs_mode", "rgb") == "state":
            cfg["obs_mode"] = "rgb+state"
    cfg["house"] = house
    if num_envs is None:
        cfg["num_envs"] = min(int(episodes), 256) if backend == "grid" else 1
    else:
        cfg["num_envs"] = int(num_envs)
    return cfg


def _own_weights(bundle, k: int) -> list[float]:
    """The fixed weights a baseline was trained with (uniform when its config does not fix them)."""
    rw = bundle.config.get("env", {}).get("reward_weights") or {}
    if rw.get("mode") == "fixed" and rw.get("weights") is not None:
        return [float(x) for x in rw["weights"]]
    return [1.0 / k] * k


def eval_processes(c: dict) -> int:
    """``processes``: an int >= 1, or ``auto`` (the cores this process may use, at most 4)."""
    from pbrl.evaluation.processes import process_count

    return process_count(c.get("processes", 1), "processes", most=4)


def check_eval_config(c: dict) -> None:
    """Errors naming the bad entry, before anything is run or written."""
    if c["policy"] not in POLICIES:
        raise ValueError(f"unknown policy {c['policy']!r}; choose one of {', '.join(POLICIES)}")
    if c["policy"] == "ours" and not _as_list(c["checkpoint"]):
        raise ValueError("policy=ours needs checkpoint=PATH (or run policy=random|scripted|untrained without one)")
    if c["policy"] != "ours" and _as_list(c["checkpoint"]):
        raise ValueError(f"policy={c['policy']} runs without a checkpoint; drop checkpoint= or use policy=ours")
    if int(c["episodes"]) < 1:
        raise ValueError(f"episodes must be >= 1, got {c['episodes']}")
    if c["nu"] != "auto":
        prioritized_weights(["x"], c["nu"])  # validates ν
    if int(c["workers"]) < 1:
        raise ValueError(f"workers must be >= 1, got {c['workers']}")
    if int(c["workers"]) > 1 and (c["policy"] == "scripted" or "paths" in _as_list(c["plots"])):
        raise ValueError("policy=scripted and plots=[paths] read the task in this process: they need workers=1")
    if eval_processes(c) > 1 and int(c["workers"]) > 1:
        raise ValueError(
            "processes > 1 shares episodes out to processes, workers > 1 steps envs in processes: choose one"
        )
    bad = [p for p in _as_list(c["plots"]) if p not in PLOTS]
    if bad:
        raise ValueError(f"unknown plot(s) {bad}; choose from {', '.join(PLOTS)}")


def check_eval_inputs(c: dict) -> None:
    """:func:`check_eval_config` plus what the checkpoint files and the plot config say, before any env or
    network is built: each checkpoint is readable (``load_checkpoint``) and of the evaluation's task, the
    house preset exists, the plots name the task's objectives."""
    from pbrl.envs.houses.presets import get_preset
    from pbrl.evaluation import plots as P
    from pbrl.training.checkpoint import load_checkpoint

    check_eval_config(c)
    paths = [*_as_list(c["checkpoint"]), *_as_list(c["baselines"]["embclip"]), *_as_list(c["baselines"]["prioritized"])]
    task, objectives_env = c["env"].get("task"), c["env"]  # the env whose task and options fix the objectives
    for i, path in enumerate(paths):
        if not Path(str(path)).exists():
            raise FileNotFoundError(f"checkpoint {path} does not exist")
        trained_env = load_checkpoint(path, mmap=True)["config"].get("env") or {}  # the config only
        own = trained_env.get("task")
        if task is not None and own is not None and own != task:
            raise ValueError(
                f"checkpoint {path} is a {own} policy (trained on task={own}), but this evaluation is "
                f"task={task}; pass task={own} or a {task} checkpoint"
            )
        task = task or own
        if i == 0:
            objectives_env = trained_env
    if c["env"]["house"].get("preset") is not None:
        get_preset(str(c["env"]["house"]["preset"]))
    P.check_plot_config(c, task_objectives(task or "objectnav", objectives_env))


# ----------------------------------------------------------------------------- methods
@dataclass
class Checkpoints:
    """The loaded checkpoints of one table, all of one task."""

    ours: list
    embclip: Any
    prioritized: list

    @property
    def all(self) -> list:
        return self.ours + ([self.embclip] if self.embclip is not None else []) + self.prioritized


def load_checkpoints(c: dict, pool: EnvPool) -> tuple[str, tuple[str, ...], Checkpoints]:
    """Load every checkpoint; returns (task, objectives, checkpoints). Another task is an error naming the file.

    Each checkpoint's eval env is built into ``pool`` as soon as it is loaded: while an env lives SAPIEN
    keeps its render device, so the next ``load_policy`` (which builds and drops an env) does not pay
    the device's first frame again (~10 s with lavapipe on a loaded CPU).
    """

    task = c["env"].get("task")

    def load(path):
        nonlocal task
        bundle = load_checkpoint_policy(path, task)
        task = task or bundle.task
        pool.for_checkpoint(bundle)
        return bundle

    ours = [load(p) for p in _as_list(c["checkpoint"])]
    embclip = load(c["baselines"]["embclip"]) if c["baselines"]["embclip"] else None
    prioritized = [load(p) for p in _as_list(c["baselines"]["prioritized"])]
    ck = Checkpoints(ours, embclip, prioritized)
    task = task or "objectnav"
    if ck.all:
        objectives = tuple(ck.all[0].objectives)
        for b in ck.all[1:]:
            if tuple(b.objectives) != objectives:
                raise ValueError(f"checkpoint {b.path} has objectives {b.objectives}, not {list(objectives)}")
    else:
        objectives = task_objectives(task, c["env"])
    return task, tuple(objectives), ck


def task_objectives(task: str, env_cfg: dict) -> tuple[str, ...]:
    """The objective names of ``task`` under the env config (FleeNav's fourth with ``weighted_distance``)."""
    from pbrl.envs.tasks.fleenav import fleenav_objectives
    from pbrl.envs.tasks.objectives import OBJECTNAV_OBJECTIVES

    return fleenav_objectives(bool(env_cfg.get("weighted_distance"))) if task == "fleenav" else OBJECTNAV_OBJECTIVES


def table_nu(c: dict, task: str, ck: Checkpoints) -> float:
    """ν: the configured one, or the paper's for the task and house preset."""
    if c["nu"] != "auto":
        return float(c["nu"])
    preset = c["env"]["house"].get("preset")
    if preset is None and ck.all:
        preset = ck.all[0].config["env"].get("house", {}).get("preset")
    return default_nu(task, preset)


def build_methods(
    c: dict, task: str, objectives: tuple[str, ...], nu: float, ck: Checkpoints, pool: EnvPool
) -> list[Method]:
    """Envs (in ``pool``, which the caller closes) and runners for every method of the table."""
    from pbrl.envs.tasks import EPISODE_METRICS

    run_kw = {
        "deterministic": bool(c["deterministic"]),
        "metric_keys": EPISODE_METRICS[task],
        "max_steps": int(c["env"]["max_steps"]),
    }
    methods: list[Method] = []
    if ck.ours:
        for b in ck.ours:
            env = pool.for_checkpoint(b)
            name = "Promptable Behaviors" if len(ck.ours) == 1 else f"Promptable Behaviors ({Path(b.path).stem})"
            runner = EpisodeRunner(env, b.actor_critic.get_policy_operator(), objectives, **run_kw)
            methods.append(
                Method(
                    name,
                    runner,
                    prioritized_weights(objectives, nu),
                    {"path": b.path, "sha256": b.sha256, "step": b.step},
                )
            )
    else:
        env_cfg = eval_env_config(configured_env(c["env"], task), c["env"].get("num_envs"), int(c["episodes"]))
        env = pool.plain(env_cfg)
        policy: Any
        if c["policy"] == "random":
            policy = RandomPolicy(env.action_spec)
        elif c["policy"] == "scripted":
            policy = ScriptedPolicy(env, float(c["random_prob"]))
        else:
            from pbrl.training.env_factory import untrained_policy

            env, ac = untrained_policy(env, c.get("model"), len(objectives), seed=int(c["seed"]))
            policy = ac.get_policy_operator()
        runner = EpisodeRunner(env, policy, objectives, **run_kw)
        methods.append(Method(c["policy"], runner, prioritized_weights(objectives, nu)))
    if ck.embclip is not None:
        b = ck.embclip
        runner = EpisodeRunner(pool.for_checkpoint(b), b.actor_critic.get_policy_operator(), objectives, **run_kw)
        methods.append(
            Method(
                "EmbCLIP",
                runner,
                [(None, _own_weights(b, len(objectives)))],
                {"path": b.path, "sha256": b.sha256, "step": b.step},
            )
        )
    if ck.prioritized:
        methods.append(_prioritized_method(ck.prioritized, objectives, nu, pool, run_kw))
    return methods


def _prioritized_method(bundles, objectives, nu, pool: EnvPool, run_kw: dict) -> Method:
    """Prioritized EmbCLIP: checkpoint i prioritises objective i (its config's ``baseline.objective`` when set)."""
    if len(bundles) != len(objectives):
        raise ValueError(
            f"baselines.prioritized needs one checkpoint per objective ({len(objectives)}: "
            f"{', '.join(objectives)}), got {len(bundles)}"
        )
    order = []
    for i, b in enumerate(bundles):
        j = (b.config.get("baseline") or {}).get("objective", i)
        order.append(int(j))
    if sorted(order) != list(range(len(objectives))):
        raise ValueError(
            f"baselines.prioritized: the checkpoints prioritise objectives {order}; need each of "
            f"0..{len(objectives) - 1} once"
        )
    runners, rows, ckpts = [], [], []
    spiked = dict(prioritized_weights(objectives, nu)[1:])
    for i, b in sorted(zip(order, bundles), key=lambda t: t[0]):
        env = pool.for_checkpoint(b)
        runners.append(EpisodeRunner(env, b.actor_critic.get_policy_operator(), objectives, **run_kw))
        rows.append(
            (objectives[i], _own_weights(b, len(objectives)) if b.config.get("baseline") else spiked[objectives[i]])
        )
        ckpts.append({"path": b.path, "sha256": b.sha256, "step": b.step})
    return Method("Prioritized EmbCLIP", runners[0], rows, {"checkpoints": ckpts}, row_runners=runners)


# ----------------------------------------------------------------------------- running
def _write(path: Path, text: str) -> Path:
    """Write through a temporary file and rename: a failure never leaves half a file over a good one."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def load_replay(path: str | Path, episodes: int, task: str) -> tuple[str, list[dict]]:
    """The episodes of another evaluation's ``episodes.jsonl`` (``pbrl eval replay=PATH``): its first
    method's uniform row, as reset options (house, start pose, ObjectNav goal), and their house preset.
    Every row here then starts the same ``episodes`` episodes as that table's rows, so a transfer (grid →
    SAPIEN) compares the two backends on paired episodes. The file is data: JSON, checked entry by entry."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"replay={path}: no such file (an episodes.jsonl written by pbrl eval)")
    first, starts, preset = None, [], None
    for n, line in enumerate(p.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError as err:
            raise ValueError(f"replay={path}: line {n} is not JSON ({err.msg}); a truncated file?") from None
        if not isinstance(e, dict):
            raise ValueError(f"replay={path}: line {n} is not an episode record")
        first = e.get("method") if first is None else first
        if e.get("method") != first or e.get("prioritized") is not None:
            continue
        house, start = e.get("house"), e.get("start")
        try:
            goal = e["goal"] if task == "objectnav" else None
            starts.append(reset_options(house["seed"], start["position"][:2], start["heading"], goal))
            here = str(house["preset"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(
                f"replay={path}: line {n} lacks its house, start or goal ({type(err).__name__}: {err}); "
                "files from before start poses were recorded cannot be replayed"
            ) from None
        if preset not in (None, here):
            raise ValueError(f"replay={path}: line {n} is of house preset {here!r}, earlier ones {preset!r}")
        preset = here
    if len(starts) < episodes:
        raise ValueError(f"replay={path}: {len(starts)} episodes in its uniform row, episodes={episodes} asked for")
    return preset, starts[:episodes]


def check_replay(methods: list[Method], preset: str) -> None:
    """Each runner can replay: one env per batch, houses of the replayed preset (before any episode)."""
    for m in methods:
        for runner in m.row_runners or [m.runner]:
            if runner.batch_size != 1:
                raise ValueError(
                    f"replay= runs one episode per batch; {m.name}'s env holds {runner.batch_size} (set env.num_envs=1)"
                )
            if runner.house_preset != preset:
                raise ValueError(
                    f"replay=: its episodes are in {preset!r} houses, {m.name}'s env builds {runner.house_preset!r} "
                    f"(set env.house.preset={preset})"
                )


def evaluate_methods(
    methods: list[Method], episodes: int, seed: int, out_dir: Path, starts: list[dict] | None = None
) -> list[TableRow]:
    """Run every row of every method. Episodes are appended to ``episodes.jsonl.partial`` as they
    finish (kept if the run dies); ``episodes.jsonl``, row by row, is written once all rows are done.
    ``starts``: every row replays these episodes (:func:`load_replay`), episode-major where one runner
    serves all rows (:meth:`EpisodeRunner.run_rows`: the SAPIEN env builds each house once for them)."""
    total = sum(len(m.rows) for m in methods) * episodes
    partial = out_dir / "episodes.jsonl.partial"
    rows: list[TableRow] = []
    lines: list[str] = []  # episodes.jsonl: row by row, each row's episodes in order
    with open(partial, "w") as log, tqdm(total=total, desc="eval", unit="episode") as bar:

        def line(m: Method, prio: str | None, r: EpisodeResult) -> str:
            return json.dumps({"method": m.name, "prioritized": prio, **r.to_json()}) + "\n"

        def record(mi: int, i: int, results: list[EpisodeResult]) -> None:  # as they finish, in any order
            log.write("".join(line(methods[mi], methods[mi].rows[i][0], r) for r in results))
            log.flush()

        for mi, m in enumerate(methods):
            if starts is not None and m.row_runners is None:
                bar.set_postfix_str(f"{m.name} · every row of each episode")
                per_w = m.runner.run_rows(
                    [w for _, w in m.rows],
                    episodes,
                    seed=seed,
                    progress=bar,
                    starts=starts,
                    on_results=functools.partial(record, mi),
                )
            else:
                per_w = []
                for i, (prio, w) in enumerate(m.rows):
                    bar.set_postfix_str(f"{m.name} · {prio or 'uniform'}")
                    per_w.append(m.runner_for(i).run(w, episodes, seed=seed, progress=bar, starts=starts))
                    record(mi, i, per_w[-1])
            uniform, per_row = None, []
            for (prio, w), results in zip(m.rows, per_w):
                lines.extend(line(m, prio, r) for r in results)
                rows.append(row_from_episodes(m.name, prio, results, reward_weights=w))
                per_row.append((prio, results))
                if prio is None:
                    uniform = results
                elif uniform is not None:
                    rows[-1].changed = changed_episodes(uniform, results)
            margins = promptability_margins(per_row)
            for r in rows[len(rows) - len(per_row) :]:
                r.margin = margins.get(r.prioritized)
    (out_dir / "episodes.jsonl").write_text("".join(lines))
    partial.unlink()
    return rows


def run_eval(cfg: dict) -> dict:
    """Check everything, build, run; write table.md / table.csv / episodes.jsonl (+ plots) to ``out_dir``
    and return the table's rows and the written paths (the work of ``pbrl eval``)."""
    from pbrl.evaluation import plots as P

    c = to_plain(cfg)
    check_eval_config(c)
    pool = EnvPool(env_overrides(c["env"]), int(c["workers"]), c["env"].get("num_envs"), int(c["episodes"]))
    processes = None
    try:
        task, objectives, ck = load_checkpoints(c, pool)
        P.check_plot_config(c, objectives)
        nu = table_nu(c, task, ck)
        replay = load_replay(c["replay"], int(c["episodes"]), task) if c.get("replay") else None
        paths_seed = c["paths"].get("seed")
        if replay is not None and "paths" in _as_list(c["plots"]) and paths_seed not in (None, c["seed"]):
            raise ValueError(
                f"paths.seed={paths_seed} with replay=: the paths episode is the replayed table's first; "
                "leave paths.seed unset"
            )
        methods = build_methods(c, task, objectives, nu, ck, pool)
        if replay is not None:
            check_replay(methods, replay[0])
        if eval_processes(c) > 1:
            from pbrl.evaluation.processes import EpisodeProcesses

            processes = EpisodeProcesses(c, eval_processes(c))
            processes.share(methods)
        out_dir = Path(c["out_dir"])
        out_dir.mkdir(parents=True, exist_ok=True)
        starts = replay[1] if replay is not None else None
        rows = evaluate_methods(methods, int(c["episodes"]), int(c["seed"]), out_dir, starts)
        table: EvalTable = build_table(rows, task, objectives, nu=nu)
        files = {
            "table_md": _write(out_dir / "table.md", table.to_markdown()),
            "table_csv": _write(out_dir / "table.csv", table.to_csv()),
            "episodes": out_dir / "episodes.jsonl",
        }
        for name in _as_list(c["plots"]):
            files.update(P.PLOT_RUNNERS[name](methods[0], objectives, c, out_dir, starts))
    finally:
        if processes is not None:
            processes.close()
        pool.close()
    sweep_data = json.loads(Path(files["sweep_data"]).read_text()) if "sweep_data" in files else {}
    return {
        "task": task,
        "nu": nu,
        "episodes": int(c["episodes"]),
        "promptability": {m: f"{s}/{n}" for m, (s, n) in table.promptability.items()},
        "rows": [
            {
                "method": r.method,
                "prioritized": r.prioritized,
                "metrics": r.metrics,
                "changed": r.changed,
                "margin": r.margin,
            }
            for r in rows
        ],
        "spearman": sweep_data.get("spearman"),
        "effect_size": sweep_data.get("effect_size"),
        "slope": sweep_data.get("slope"),
        "checkpoints": [m.checkpoint for m in methods if m.checkpoint],
        "files": {k: str(v) for k, v in files.items()},
    }
