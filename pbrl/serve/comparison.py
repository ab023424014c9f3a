"""Group trajectory comparison with a person as the labeller (paper Algorithm 1, Sec. 4.2).

``run_group_session`` in :mod:`pbrl.preferences.sessions` runs Algorithm 1 as one blocking loop
around a labeller callback; a web page instead answers one query per request. This session keeps
the same steps, one round at a time: draw the two weight groups inside the feasible set
(:class:`GroupQueryGenerator`), roll the policy out at the 2M weights (on a background thread,
with progress), show them, take the label (left / right / can't tell), refit the learner
(posterior mean and std from the SMC posterior), and – with active queries – pick the next query
among ``num_candidates`` rolled-out candidates by I(y; w) (:func:`select_group_query`).

It stops after ``num_queries`` answers, or earlier with active queries when the posterior is
confident (every objective's posterior std ≤ ``stop_std``) or no candidate query is expected to
tell more than ``min_information`` nats about w.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from pbrl.preferences.active import select_group_query
from pbrl.preferences.comparisons import PREFER_FIRST, PREFER_SECOND, SKIP, GroupComparisons, GroupQuery
from pbrl.preferences.estimate import WeightEstimate
from pbrl.preferences.group import GroupComparisonLearner, GroupQueryGenerator
from pbrl.serve.policy_runner import PolicyRunner, Trajectory

CHOICES = {"left": PREFER_FIRST, "right": PREFER_SECOND, "cant_tell": SKIP}


class AnswerError(ValueError):
    """An answer that cannot be taken (already answered, no query shown, session finished)."""


@dataclass
class ShownQuery:
    """The query on the page: its index, the weight groups, and the rollouts of both groups."""

    index: int
    query: GroupQuery
    first: list[Trajectory]
    second: list[Trajectory]
    information: float | None = None


@dataclass
class Progress:
    done: int = 0
    total: int = 0
    message: str = ""


def continue_or_finish(session, answers: int) -> None:
    """After an answer: stop at the set number N, or (active queries) once every objective's posterior
    std is at most ``stop_std``; otherwise prepare the next query. Shared by the live Compare session
    and dataset labelling, which have the same stopping rule."""
    if answers >= session.num_queries:
        session._finish(f"{answers} answers, the set number N = {session.num_queries}")
    elif (
        session.active
        and session.estimate is not None
        and session.estimate.std is not None
        and float(np.max(session.estimate.std)) <= session.stop_std
    ):
        session._finish(f"confident: every objective's posterior std ≤ {session.stop_std}")
    else:
        session._prepare_in_background()


@dataclass
class ComparisonSession:
    runner: PolicyRunner
    learner: GroupComparisonLearner
    group_size: int = 2
    num_queries: int = 10
    active: bool = True
    num_candidates: int = 3
    gap: float = 0.1
    stop_std: float = 0.05
    min_information: float = 0.01
    seed: int = 0
    data: GroupComparisons = field(init=False)
    shown: ShownQuery | None = field(init=False, default=None)
    estimate: WeightEstimate | None = field(init=False, default=None)
    estimates: list[dict] = field(init=False, default_factory=list)
    status: str = field(init=False, default="generating")  # generating | waiting | done | error
    stop_reason: str | None = field(init=False, default=None)
    error: str | None = field(init=False, default=None)
    progress: Progress = field(init=False, default_factory=Progress)

    def __post_init__(self):
        k = self.runner.num_objectives
        self.data = GroupComparisons.empty(k, self.group_size, self.runner.objectives)
        self.generator = GroupQueryGenerator(k, self.group_size, gap=self.gap, seed=self.seed)
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._cancelled = threading.Event()

    def cancel(self) -> None:
        """Stop preparing queries (a new session replaced this one): the background thread ends after
        the rollout it is in, instead of finishing a query nobody will see."""
        self._cancelled.set()

    # ------------------------------------------------------------------ rounds
    def start(self) -> None:
        """Prepare the first query in the background."""
        self._prepare_in_background()

    def _prepare_in_background(self):
        with self._lock:
            self.status = "generating"
        self._thread = threading.Thread(target=self._prepare_next, name="pbrl-compare", daemon=True)
        self._thread.start()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def episode_seed(self, index: int) -> int:
        """All 2M trajectories of query ``index`` start from this episode (same house, start, goal)."""
        return self.seed * 1000 + index

    def answered_trajectories(self) -> list[Trajectory]:
        """The rollouts behind every answered query, group 1 then group 2 (from the runner's cache)."""
        if self.data.queries is None:
            return []
        return [
            self.runner.rollout(w, self.episode_seed(n))
            for n, q in enumerate(self.data.queries)
            for w in (*q.weights_first, *q.weights_second)
        ]

    def _constraints(self):
        if len(self.data) == 0:
            return None
        c = self.learner.constraint_report(self.data).constraints
        return c if len(c) else None

    def _prepare_next(self):
        try:
            index = len(self.data)
            constraints = self._constraints()
            samples = self.estimate.samples if self.estimate is not None else None
            use_active = self.active and samples is not None
            if use_active:
                queries = [self.generator.propose(constraints, posterior_samples=samples, active=True)]
                queries += [self.generator.propose(constraints) for _ in range(self.num_candidates - 1)]
            else:
                queries = [self.generator.propose(constraints)]
            episode_seed = self.episode_seed(index)
            total = len(queries) * 2 * self.group_size
            with self._lock:
                self.progress = Progress(0, total, f"rolling out query {index + 1}")
            rolled = []
            with tqdm(total=total, desc=f"query {index + 1} rollouts", unit="episode") as bar:
                for q in queries:
                    groups = []
                    for weights in (q.weights_first, q.weights_second):
                        trajs = []
                        for w in weights:
                            if self._cancelled.is_set():
                                return
                            trajs.append(self.runner.rollout(w, episode_seed))
                            bar.update(1)
                            with self._lock:
                                self.progress.done += 1
                        groups.append(trajs)
                    rolled.append(groups)
            information = None
            best = 0
            if use_active:
                r1s = np.stack([self._sums(g[0]) for g in rolled])
                r2s = np.stack([self._sums(g[1]) for g in rolled])
                best, information = select_group_query(
                    samples,
                    r1s,
                    r2s,
                    alpha=self.learner.alpha,
                    rationality=self.learner.rationality,
                    rng=self.seed + index,
                )
            with self._lock:
                if use_active and information < self.min_information:
                    self._finish(
                        f"no candidate query is expected to tell more than {self.min_information} nats "
                        f"about w (best {information:.4f})"
                    )
                    return
                self.shown = ShownQuery(index, queries[best], rolled[best][0], rolled[best][1], information)
                self.status = "waiting"
        except Exception as e:  # shown on the page; the data collected so far is kept
            with self._lock:
                self.status, self.error = "error", f"{type(e).__name__}: {e}"

    def _sums(self, trajectories) -> np.ndarray:
        """(M, K) sub-reward sums in the policy's training-reward units (raw where it has none)."""
        r = np.stack([t.sub_rewards for t in trajectories])
        units = getattr(getattr(self.runner, "policy", None), "units", None)
        return r if units is None else r * units

    def _finish(self, reason: str):
        self.status, self.stop_reason, self.shown = "done", reason, None

    # ------------------------------------------------------------------ answers
    def answer(self, query_index: int, choice: str) -> WeightEstimate | None:
        """Record the person's label for the query on the page; refit; start the next round or stop."""
        if choice not in CHOICES:
            raise AnswerError(f"unknown choice {choice!r}; choose one of {sorted(CHOICES)}")
        with self._lock:
            if self.status == "done":
                raise AnswerError(
                    f"the comparison session is finished ({self.stop_reason}); its {len(self.data)} answers are kept"
                )
            if query_index < len(self.data):
                raise AnswerError(
                    f"query {query_index + 1} was already answered; its answer is kept "
                    f"({len(self.data)} answers so far)"
                )
            if self.shown is None or self.shown.index != query_index:
                raise AnswerError(f"query {query_index + 1} is not on the page yet (status: {self.status})")
            s = self.shown
            r1, r2 = self._sums(s.first), self._sums(s.second)
            self.data = self.data.append(r1, r2, CHOICES[choice], s.query)
            self.shown = None
            self.estimate = self._fit()
            continue_or_finish(self, len(self.data))
            return self.estimate

    def _fit(self) -> WeightEstimate | None:
        if self.data.num_labelled == 0 and not self.learner.informative_skips:
            return None
        est = self.learner.fit(self.data)
        self.estimates.append(
            {
                "num_answers": len(self.data),
                "weights": est.weights.tolist(),
                "std": None if est.std is None else est.std.tolist(),
            }
        )
        return est

    def load(self, data: GroupComparisons) -> None:
        """Continue from saved comparisons (a reloaded session): refit, then the next round."""
        with self._lock:
            if data.num_objectives != self.data.num_objectives or data.group_size != self.group_size:
                raise ValueError(
                    f"saved comparisons have K={data.num_objectives}, M={data.group_size}; "
                    f"this session has K={self.data.num_objectives}, M={self.group_size}"
                )
            self.data = data
            self.estimate = self._fit() if len(data) else None
            if len(data) >= self.num_queries:
                self._finish(f"{len(data)} answers loaded, the set number N = {self.num_queries}")
                return
        self._prepare_in_background()
