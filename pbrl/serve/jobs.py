"""Background jobs of the web interface (demonstration inference, behaviour rollouts), polled by the page."""

from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass, field
from typing import Any, Callable


@dataclass
class Job:
    """One piece of slow work: its progress (done / total) while running, then a result or an error."""

    id: int
    kind: str
    status: str = "running"            # running | done | error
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

    def view(self) -> dict:
        with self._lock:
            return {"id": self.id, "kind": self.kind, "status": self.status, "done": self.done, "total": self.total,
                    "message": self.message, "result": self.result, "error": self.error}


class JobBoard:
    """Starts jobs on daemon threads and keeps them by id."""

    def __init__(self):
        self._jobs: dict[int, Job] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def start(self, kind: str, total: int, work: Callable[[Job], Any]) -> Job:
        with self._lock:
            job = Job(next(self._ids), kind, total=total)
            self._jobs[job.id] = job

        def run():
            try:
                result = work(job)
                with job._lock:
                    job.result, job.status = result, "done"
            except Exception as e:  # reported to the page by the job view
                with job._lock:
                    job.error, job.status = f"{type(e).__name__}: {e}", "error"

        threading.Thread(target=run, name=f"pbrl-job-{job.id}", daemon=True).start()
        return job

    def get(self, job_id: int) -> Job:
        with self._lock:
            if job_id not in self._jobs:
                raise KeyError(f"no job {job_id}")
            return self._jobs[job_id]
