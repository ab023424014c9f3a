"""``pbrl train``: multi-objective PPO (paper Sec. 3.2), the Hydra app over ``pbrl/configs/train.yaml``
(configs are read from the ``pbrl.configs`` module, so it works from an installed package).

    pbrl train experiment=cpu_quick
    pbrl train -m baseline=prioritized baseline.objective=0,1,2,3,4
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import hydra
from omegaconf import DictConfig

from pbrl.commands import common

#: ``pbrl train task=X`` -> the model group task X needs when the command line names no ``model=`` and no
#: ``experiment=`` (a task config cannot override the model group itself: Hydra applies a config's
#: defaults overrides only to entries listed before it, and ``task`` is first in train.yaml's defaults).
TASK_MODELS = {"mo_gym": "state_mlp"}


def train_overrides(overrides: list[str]) -> list[str]:
    """``overrides`` plus ``model=<TASK_MODELS[task]>`` where the task needs a model the defaults do not pick."""

    def value(key):
        found = [o.split("=", 1)[1] for o in overrides if o.lstrip("+~").split("=", 1)[0] == key and "=" in o]
        return found[-1] if found else None

    task = value("task")
    if task in TASK_MODELS and value("model") is None and value("experiment") is None:
        return [f"model={TASK_MODELS[task]}", *overrides]
    return overrides


def run(c: dict) -> dict:
    """Train (or resume / find finished) the run of the plain config ``c``; prints one summary line."""
    os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")
    from pbrl.training.ppo import train

    ranks = int(c.get("ranks") or 1)
    if ranks > 1 and "WORLD_SIZE" not in os.environ:  # launch the ranks here (under torchrun they exist)
        import json
        from pathlib import Path

        from pbrl.training.config import check_train_config
        from pbrl.training.distributed import launch_local

        check_train_config(c)  # bad input: one error here, not one per rank
        launch_local(train, c, ranks)
        summary = json.loads((Path(c["run_dir"]) / "summary.json").read_text())
    else:
        summary = train(c)
    print(f"pbrl train: {summary['frames']} frames, {summary['updates']} updates; checkpoint {summary['checkpoint']}")
    return summary


def compose(overrides: list[str], run_dir) -> dict:
    """The train config of ``overrides`` as plain dicts, with ``run_dir`` set (outside a Hydra run there is
    no ``hydra:runtime.output_dir`` to take it from): the demo's train stage."""
    from omegaconf import OmegaConf

    cfg = common.load_config("train", train_overrides(list(overrides)))
    OmegaConf.update(cfg, "run_dir", str(run_dir))
    return common.to_plain(cfg)


def parallel_runs(value) -> int:
    """``train.parallel`` of the demo: an int >= 1, or ``auto`` (the cores this process may use)."""
    from pbrl.evaluation.processes import process_count

    return process_count(value, "train.parallel")


def _frames_done(run_dir: Path) -> int:
    """The frames a run's ``metrics.jsonl`` has logged so far (0 before its first update)."""
    try:
        lines = (Path(run_dir) / "metrics.jsonl").read_bytes().rstrip().splitlines()
        return int(json.loads(lines[-1])["frames"]) if lines else 0
    except (OSError, ValueError, KeyError):  # not there yet, or a line being written
        return 0


def _lane(tasks, results, caches: dict) -> None:
    """A side-by-side lane's process: the chains of runs it takes from ``tasks`` (lists of (name, config);
    None: no more), each run after the one before, each with its stdout and stderr in its
    ``<run_dir>/train.log``, starting from the parent's generated houses (``caches``, of
    ``pbrl.envs.grid_env.cache_state``). It tells ``results`` when a run starts and how it ended; a run
    that raises is logged, the rest of its chain (which starts from it) is skipped, and the lane goes on
    with the next chain. One process per lane, not per run: a process spends ~20 s (imports, the caches)
    before its first frame."""
    from pbrl.envs.grid_env import load_cache_state

    load_cache_state(caches)
    while (chain := tasks.get()) is not None:
        for i, (name, c) in enumerate(chain):
            if not _lane_run(name, c, results):
                for later, _ in chain[i + 1 :]:
                    results.put(("skip", later, name))
                break


def _lane_run(name: str, c: dict, results) -> bool:
    """One run of a lane (``_lane``), its output in its ``train.log``; whether it ended well."""
    import sys
    import traceback

    log = Path(c["run_dir"]) / "train.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    results.put(("start", name))
    ok = True
    with open(log, "a") as f:
        sys.stdout.flush(), sys.stderr.flush()
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        try:
            run(c)
        except Exception:
            traceback.print_exc()
            ok = False
        sys.stdout.flush(), sys.stderr.flush()
    results.put(("end", name, ok))
    return ok


def run_side_by_side(named: list, parallel: int) -> None:
    """Train the independent runs ``named`` ((name, plain config), each with its ``run_dir``; or a chain,
    a list of them, whose runs one lane trains in order, as a run that starts from the one before it)
    ``parallel`` at a time, in as many spawned lane processes (``_lane``), each taking the next run or
    chain when it finishes one, the longest (most frames) first; one progress bar over all.

    Why: a run collects on one thread and updates on ``update_threads`` (2), so alone it leaves a core
    idle while it collects. On 2 cores the demo's four specialists took 219 s in two lanes against 307 s
    one after another (``benchmarks/side_by_side.py``, session 34; a process per run: 258 s, and four at
    a time no faster, session 33). The processes' OpenMP threads are passive (``passive_openmp``). A run's
    bytes do not depend on the process it runs in, nor on the runs before it there (its threads and
    seeds are its config's). Each lane starts with this process's generated houses and distance fields
    (``pbrl.envs.grid_env.cache_state``), as a run in this process would. Each run's output goes to
    ``<run_dir>/train.log``; a run that fails is named with the last line of its log once the others
    have finished (their checkpoints are kept, and a rerun resumes them)."""
    import multiprocessing as mp
    import queue

    from tqdm import tqdm

    from pbrl.envs.grid_env import cache_state
    from pbrl.training.distributed import passive_openmp

    spawn = mp.get_context("spawn")
    caches = cache_state()  # the houses this process generated (the first run's): not generated again
    chains = [list(item) if isinstance(item, list) else [item] for item in named]
    configs = {name: c for chain in chains for name, c in chain}
    total = {name: int(c["collector"]["total_frames"]) for name, c in configs.items()}
    tasks, results = spawn.Queue(), spawn.Queue()
    for chain in sorted(chains, key=lambda ch: -sum(total[name] for name, _ in ch)):
        tasks.put(chain)
    lanes = min(parallel, len(chains))
    for _ in range(lanes):
        tasks.put(None)
    done, running, failed = set(), set(), {}  # failed: name -> why

    def last_line(name):
        log = Path(configs[name]["run_dir"]) / "train.log"
        lines = log.read_text(errors="replace").strip().splitlines() if log.exists() else []
        return lines, (lines[-1] if lines else "(no output)"), log

    bar = tqdm(total=sum(total.values()), unit="frame", unit_scale=True, dynamic_ncols=True)
    bar.set_description(f"{len(configs)} runs, {lanes} at a time")
    with passive_openmp():  # read by each child's OpenMP when it starts
        procs = [spawn.Process(target=_lane, args=(tasks, results, caches), name=f"lane {i}") for i in range(lanes)]
        try:
            for proc in procs:
                proc.start()
            while len(done) + len(failed) < len(configs):  # until every run has ended
                try:
                    msg = results.get(timeout=0.5)
                except queue.Empty:
                    msg = None
                    if not any(p.is_alive() for p in procs) and results.empty():
                        break  # every lane ended (one that crashed leaves its run unfinished)
                if msg and msg[0] == "start":
                    running.add(msg[1])
                elif msg and msg[0] == "skip":  # the run its chain starts it from failed
                    failed[msg[1]] = f"not run: it starts from {msg[2]}, which failed"
                elif msg:
                    _, name, ok = msg
                    running.discard(name)
                    lines, last, log = last_line(name)
                    if ok:
                        done.add(name)
                        said = [x for x in lines if x.startswith("pbrl train:")]  # its summary line
                        bar.write(f"  {name}: {said[-1] if said else last}")
                    else:
                        failed[name] = f"{last}  [log: {log}]"
                shown = sum(total[n] for n in done) + sum(
                    min(_frames_done(configs[n]["run_dir"]), total[n]) for n in running
                )
                bar.update(shown - bar.n)
        finally:
            bar.close()
            for proc in procs:  # interrupted: the runs stop where their checkpoints are
                if proc.is_alive() and len(done) + len(failed) < len(configs):
                    proc.terminate()
                proc.join()
    exits = ", ".join(str(p.exitcode) for p in procs)
    for name in configs.keys() - done - failed.keys():  # left by a lane that died
        _, last, log = last_line(name)
        failed[name] = f"its process ended (exit codes {exits}): {last}  [log: {log}]"
    if failed:
        raise RuntimeError("; ".join(f"train ({name}) failed: {why}" for name, why in failed.items()))


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="train")
def app(cfg: DictConfig) -> None:
    run(common.to_plain(cfg))


def main(argv: list[str]) -> int:
    """``pbrl train <argv>``; from Python a failing job is Hydra's report on stderr and ``SystemExit(1)``
    unless ``HYDRA_FULL_ERROR`` is set (``pbrl.cli.command_line`` sets it and reports one line)."""
    return common.run_app(app, "train", train_overrides(list(argv)), raise_errors=False)
