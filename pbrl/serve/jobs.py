"""Background jobs of the web interface (demonstration inference, behaviour rollouts), polled by the page.

One bounded queue: jobs run one at a time on a single worker thread, at most ``max_pending`` wait
or run at once (more: :class:`JobQueueFull`, answered 429), and only the ``keep_finished`` most
recent finished jobs are kept (with their results); older ones are forgotten (404 when polled).
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any


class JobQueueFull(RuntimeError):
    """Too many jobs waiting or running: try again when one has finished (HTTP 429)."""


@dataclass
class Job:
    """One piece of slow work: its progress (done / total) while running, then a result or an error."""

    id: int
    kind: str
    status: str = "queued"  # queued | running | done | error
    done: int = 0
    total: int = 0
    message: str = ""
    result: Any = None
    error: str | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def advance(self, n: int = 1, message: str | None = None):
        with self._lock:
            self.done += n
            if message is not None:
                self.message = message

    @property
    def finished(self) -> bool:
        return self.status in ("done", "error")

    def view(self) -> dict:
        with self._lock:
            return {
                "id": self.id,
                "kind": self.kind,
                "status": self.status,
                "done": self.done,
                "total": self.total,
                "message": self.message,
                "result": self.result,
                "error": self.error,
            }


class JobBoard:
    """Runs jobs one at a time on one worker thread; bounded in pending jobs and in kept finished ones."""

    def __init__(self, max_pending: int = 4, keep_finished: int = 32):
        if int(max_pending) < 1 or int(keep_finished) < 0:
            raise ValueError(
                f"jobs.max_pending must be >= 1 and jobs.keep_finished >= 0, got {max_pending}, {keep_finished}"
            )
        self.max_pending = int(max_pending)
        self.keep_finished = int(keep_finished)
        self._jobs: OrderedDict[int, Job] = OrderedDict()
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pbrl-job")

    def pending(self) -> int:
        with self._lock:
            return sum(not j.finished for j in self._jobs.values())

    def start(self, kind: str, total: int, work: Callable[[Job], Any]) -> Job:
        """Queue ``work(job)``; :class:`JobQueueFull` when ``max_pending`` jobs are already queued or running."""
        with self._lock:
            busy = sum(not j.finished for j in self._jobs.values())
            if busy >= self.max_pending:
                raise JobQueueFull(
                    f"the server is busy: {busy} jobs are queued or running (at most "
                    f"{self.max_pending}); try again when one has finished"
                )
            job = Job(next(self._ids), kind, total=total)
            self._jobs[job.id] = job
            self._prune()

        def run():
            with job._lock:
                job.status = "running"
            try:
                result = work(job)
                with job._lock:
                    job.result, job.status = result, "done"
            except Exception as e:  # reported to the page by the job view
                with job._lock:
                    job.error, job.status = f"{type(e).__name__}: {e}", "error"
            with self._lock:
                self._prune()

        self._executor.submit(run)
        return job

    def _prune(self) -> None:
        """Forget the oldest finished jobs beyond ``keep_finished`` (caller holds the lock)."""
        finished = [i for i, j in self._jobs.items() if j.finished]
        for i in finished[: max(0, len(finished) - self.keep_finished)]:
            del self._jobs[i]

    def get(self, job_id: int) -> Job:
        with self._lock:
            if job_id not in self._jobs:
                raise KeyError(f"no job {job_id} (unknown, or finished long ago and forgotten)")
            return self._jobs[job_id]

    def __len__(self) -> int:
        with self._lock:
            return len(self._jobs)

    def close(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)
