"""``pbrl eval processes=N``: a table's episodes shared out to N processes on a multi-core CPU.

One evaluation process steps one env batch at a time, and on a CPU neither the SAPIEN env (one env
per batch) nor the grid backend's small per-step tensors keep more than one core busy. With
``processes=N`` the parent starts N − 1 helper processes (spawned, each building the same methods from
the same config: checkpoints, envs, runners) and every :meth:`EpisodeRunner.run` / ``run_many`` is cut
into units of whole env batches (``run_rows``: one env batch under every row's ``w``), handed to
whichever process is free; the parent works on units too.

The results are those of one process, episode for episode: batch ``b`` of a run is reset with seed
``seed + b`` in whichever process runs it, a replayed episode gets its own reset options, and sampled
actions come from per-episode noise (:class:`~pbrl.evaluation.rollout.EpisodeNoise`), so nothing an
episode does depends on which process ran it or what ran before it there. Runs that keep trajectories
(``plots=[paths]``, a recorder) stay in the parent.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import threading
from collections import deque
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

import torch

from pbrl.evaluation.rollout import EpisodeResult, EpisodeRunner, batch_units

__all__ = ["EpisodeProcesses", "SharedEpisodeRunner", "batch_units", "process_count", "usable_cores"]


def usable_cores() -> int:
    """The CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def process_count(value, name: str, most: int | None = None) -> int:
    """A setting of how many processes: an int >= 1, or ``auto`` (the usable cores, at most ``most``)."""
    if value == "auto":
        return max(1, min(most or usable_cores(), usable_cores()))
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1 or auto, got {value!r}")
    return value


# ----------------------------------------------------------------------------- helper processes
_RUNNERS: list[EpisodeRunner] = []  # a helper process's runners, in the parent's order
_PROGRESS = None


class _QueueProgress:
    """A helper's progress bar: episode counts go to the parent, which advances its bar."""

    def __init__(self, q):
        self.q = q

    def update(self, n: int = 1) -> None:
        self.q.put(int(n))


def _start_helper(cfg: dict, progress_queue, threads: int) -> None:
    """Build the methods of ``cfg`` as the parent did (``pbrl.evaluation.evaluate.build_methods``)."""
    global _RUNNERS, _PROGRESS
    from pbrl.evaluation.evaluate import EnvPool, build_methods, env_overrides, load_checkpoints, table_nu

    torch.set_num_threads(threads)
    pool = EnvPool(env_overrides(cfg["env"]), 1, cfg["env"].get("num_envs"), int(cfg["episodes"]))
    task, objectives, ck = load_checkpoints(cfg, pool)
    methods = build_methods(cfg, task, objectives, table_nu(cfg, task, ck), ck, pool)
    _RUNNERS = all_runners(methods)
    _PROGRESS = _QueueProgress(progress_queue)


def _run_unit(key: int, ws, first: int, count: int, seed: int, max_steps, starts) -> list[list[EpisodeResult]]:
    """One unit in this process: episodes ``first … first + count − 1`` under each ``w`` of ``ws`` in turn."""
    return [_unit_run(_RUNNERS[key], w, first, count, seed, max_steps, starts, _PROGRESS) for w in ws]


def _unit_run(runner, w, first, count, seed, max_steps, starts, progress) -> list[EpisodeResult]:
    results = EpisodeRunner.run(
        runner, w, count, seed=seed, progress=progress, max_steps=max_steps, starts=starts, first=first
    )
    for r in results:
        r.trajectory = None
    return results


def all_runners(methods) -> list[EpisodeRunner]:
    """Every runner of a table's methods in a fixed order (a method's own, then its per-row ones)."""
    out: list[EpisodeRunner] = []
    for m in methods:
        out.append(m.runner)
        out.extend(m.row_runners or [])
    return out


# ----------------------------------------------------------------------------- parent
class EpisodeProcesses:
    """N − 1 helper processes with the table's methods, and the parent's side of sharing runs out."""

    def __init__(self, cfg: dict, processes: int):
        if processes < 2:
            raise ValueError(f"EpisodeProcesses needs >= 2 processes, got {processes}")
        self.n = int(processes)
        self.threads = max(1, usable_cores() // self.n)  # torch threads per process: the cores shared out
        ctx = mp.get_context("spawn")
        self.progress_queue = ctx.Queue()
        self.pool = ProcessPoolExecutor(
            self.n - 1, mp_context=ctx, initializer=_start_helper, initargs=(cfg, self.progress_queue, self.threads)
        )
        self.lock = threading.Lock()

    def share(self, methods) -> None:
        """Replace each method's runners by process-sharing ones (same episodes, same interface)."""
        torch.set_num_threads(self.threads)
        shared = {id(r): SharedEpisodeRunner(r, self, i) for i, r in enumerate(all_runners(methods))}
        for m in methods:
            m.runner = shared[id(m.runner)]
            if m.row_runners is not None:
                m.row_runners = [shared[id(r)] for r in m.row_runners]

    def run_units(
        self,
        runner: SharedEpisodeRunner,
        jobs: list[tuple],
        seed: int,
        max_steps,
        starts,
        progress,
        episode_major: bool = False,
        on_results=None,
    ):
        """``jobs``: (w, episodes) each; returns each job's results in episode order. A unit is one env
        batch of one job, or with ``episode_major`` one env batch of every job (all of the same size),
        run one job after another in one process (:meth:`EpisodeRunner.run_rows`). ``on_results(j,
        results)``: called in this process as each unit's results of job ``j`` arrive."""
        b = runner.batch_size
        if episode_major:
            units = deque((tuple(range(len(jobs))), first, count) for first, count in batch_units(jobs[0][1], b))
        else:
            units = deque(((j,), first, count) for j, (_, n) in enumerate(jobs) for first, count in batch_units(n, b))
        done: dict[tuple[int, int], list[EpisodeResult]] = {}
        futures: dict[Future, tuple[tuple[int, ...], int]] = {}
        bar = _LockedProgress(progress, self.lock)

        def finish(js, first, results):
            for j, res in zip(js, results):
                done[(j, first)] = res
                if on_results is not None:
                    on_results(j, res)

        stop = threading.Event()
        drain = threading.Thread(target=self._drain, args=(bar, stop), daemon=True)
        drain.start()
        try:
            while units or futures:
                while units and len(futures) < self.n - 1:  # one unit in flight per helper
                    js, first, count = units.popleft()
                    ws = [list(map(float, jobs[j][0])) for j in js]
                    f = self.pool.submit(_run_unit, runner.key, ws, first, count, seed, max_steps, starts)
                    futures[f] = (js, first)
                if units:  # the parent takes the next unit itself
                    js, first, count = units.popleft()
                    finish(
                        js,
                        first,
                        [_unit_run(runner, jobs[j][0], first, count, seed, max_steps, starts, bar) for j in js],
                    )
                else:
                    wait(list(futures), return_when=FIRST_COMPLETED)
                for f in [f for f in futures if f.done()]:
                    finish(*futures.pop(f), f.result())  # a helper's error is raised here
        finally:
            stop.set()
            drain.join()
            self._drain(bar, None)
        return [[r for first, _ in batch_units(n, b) for r in done[(j, first)]] for j, (_, n) in enumerate(jobs)]

    def _drain(self, bar, stop: threading.Event | None) -> None:
        """Advance ``bar`` by the helpers' episodes until ``stop`` (None: once, what is queued now)."""
        while True:
            try:
                bar.update(self.progress_queue.get(timeout=0.1 if stop is not None else 0.01))
            except queue.Empty:
                if stop is None or stop.is_set():
                    return

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class _LockedProgress:
    def __init__(self, bar, lock: threading.Lock):
        self.bar, self.lock = bar, lock

    def update(self, n: int = 1) -> None:
        if self.bar is not None:
            with self.lock:
                self.bar.update(n)


class SharedEpisodeRunner(EpisodeRunner):
    """An :class:`EpisodeRunner` whose runs are shared out to :class:`EpisodeProcesses`; runs that keep
    trajectories or call ``on_episode`` run in this process."""

    def __init__(self, runner: EpisodeRunner, processes: EpisodeProcesses, key: int):
        self.__dict__.update(runner.__dict__)
        self.processes, self.key = processes, key

    def run(self, weights, episodes: int, seed: int = 0, progress=None, max_steps=None, starts=None, first: int = 0):
        if self.keep_trajectory or self.on_episode is not None or first or episodes <= self.batch_size:
            return super().run(weights, episodes, seed, progress, max_steps, starts, first)
        self.check_run(weights, episodes, max_steps, starts)
        return self.processes.run_units(self, [(weights, episodes)], seed, max_steps, starts, progress)[0]

    def run_many(self, weights: Sequence[Sequence[float]], episodes: int, seed: int = 0, progress=None):
        if self.keep_trajectory or self.on_episode is not None:
            return super().run_many(weights, episodes, seed, progress)
        for w in weights:
            self.check_run(w, episodes)
        return self.processes.run_units(self, [(w, episodes) for w in weights], seed, None, None, progress)

    def run_rows(self, weights, episodes: int, seed: int = 0, progress=None, starts=None, on_results=None):
        if self.keep_trajectory or self.on_episode is not None:
            return super().run_rows(weights, episodes, seed, progress, starts, on_results)
        for w in weights:
            self.check_run(w, episodes, None, starts)
        jobs = [(w, episodes) for w in weights]
        return self.processes.run_units(self, jobs, seed, None, starts, progress, True, on_results)
