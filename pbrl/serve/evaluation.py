"""The paper's human evaluation (Sec. 4.2, Table 4) as a flow of ``pbrl serve``: the *Evaluate* tab.

For a scenario's text (``pbrl/configs/scenarios/<task>.yaml``) the page shows the served policy's
behaviour under the weights of several methods – the session's demonstration / comparison /
language estimates, the language model's reading of the scenario text itself, uniform weights,
or named weight vectors from the config – side by side on the same episode, blinded: the order
is shuffled per question and the method names are not sent to the page. The person picks the
behaviour that fits the scenario best. Every answer is appended to ``answers.csv`` and the win
rates of all answers (earlier runs included) are written to ``win_rates.csv``, both atomically
(a temporary file renamed), so an interrupted write never loses what was there.

:class:`SimulatedJudge` answers the same questions from what the page shows: it picks the
behaviour whose summed sub-rewards score best under the scenario's expert weights w*.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
import threading
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from pbrl.serve.comparison import AnswerError, Progress

ANSWER_COLUMNS = [
    "time",
    "evaluator",
    "scenario",
    "question",
    "episode_seed",
    "shown",
    "chosen",
    "position",
    "checkpoint_sha256",
    "weights",
]
WIN_RATE_COLUMNS = ["scenario", "method", "wins", "questions", "win_rate"]
ALL_SCENARIOS = "(all)"


class EvaluationFileError(ValueError):
    """An answers file that cannot be continued (not ours, damaged): it is left as it is."""


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def _csv_text(columns, rows) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def read_answers(path: Path) -> list[dict]:
    """The rows of an answers file (none if it does not exist); EvaluationFileError if it is not one."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames != ANSWER_COLUMNS:
                raise EvaluationFileError(
                    f"{path} is not a pbrl evaluation answers file (columns "
                    f"{reader.fieldnames}, expected {ANSWER_COLUMNS}); it is left untouched: "
                    "move it away or set evaluate.dir to another folder"
                )
            rows = list(reader)
    except (UnicodeDecodeError, csv.Error) as e:
        raise EvaluationFileError(f"{path} cannot be read as CSV ({e}); it is left untouched") from None
    for n, r in enumerate(rows, 2):
        shown = r["shown"].split(";")
        if None in r.values() or r["chosen"] not in shown or len(shown) < 2:
            raise EvaluationFileError(
                f"{path}: line {n} is malformed (its chosen method must be one of the "
                "methods shown); the file is left untouched"
            )
    return rows


def win_rates(rows: list[dict]) -> list[dict]:
    """Per scenario and method: how often it was shown, how often it was picked, and the ratio; plus
    the pooled rows of scenario ``(all)``. A question counts once for every method shown in it."""
    counts: dict[tuple[str, str], list[int]] = {}
    for r in rows:
        for scenario in (r["scenario"], ALL_SCENARIOS):
            for m in dict.fromkeys(r["shown"].split(";")):
                c = counts.setdefault((scenario, m), [0, 0])
                c[1] += 1
                c[0] += int(m == r["chosen"])
    out = []
    for (scenario, method), (wins, n) in sorted(counts.items(), key=lambda kv: (kv[0][0] == ALL_SCENARIOS, kv[0])):
        out.append(
            {"scenario": scenario, "method": method, "wins": wins, "questions": n, "win_rate": round(wins / n, 4)}
        )
    return out


class AnswersBoard:
    """``answers.csv`` and ``win_rates.csv`` in one folder; appends keep every earlier row."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.answers_path = self.folder / "answers.csv"
        self.win_rates_path = self.folder / "win_rates.csv"
        self._lock = threading.Lock()
        read_answers(self.answers_path)  # refuse a file we could not continue, before any question

    def rows(self) -> list[dict]:
        with self._lock:
            return read_answers(self.answers_path)

    def append(self, row: dict) -> list[dict]:
        """Add one answer; rewrite both files atomically from what is on disk plus the new row."""
        with self._lock:
            rows = read_answers(self.answers_path) + [{k: row[k] for k in ANSWER_COLUMNS}]
            _atomic_write(self.answers_path, _csv_text(ANSWER_COLUMNS, rows))
            table = win_rates(rows)
            _atomic_write(self.win_rates_path, _csv_text(WIN_RATE_COLUMNS, table))
            return table

    def table(self) -> list[dict]:
        return win_rates(self.rows())


class SimulatedJudge:
    """Picks, of a question's behaviours, the one whose summed sub-rewards r(τ) score best under w*:
    argmax w*·r(τ) (the scenario's expert weights; ties: the first shown)."""

    def __init__(self, expert_weights, objectives):
        self.w = np.asarray(expert_weights, dtype=np.float64)
        self.objectives = tuple(objectives)

    def scores(self, options: list[dict]) -> list[float]:
        return [float(self.w @ np.array([o["sub_rewards"][k] for k in self.objectives])) for o in options]

    def choose(self, question: dict) -> int:
        return int(np.argmax(self.scores(question["options"])))


@dataclass
class EvalQuestion:
    index: int
    episode_seed: int
    order: list[str]  # method names in the order shown (never sent to the page before answering)
    trajectories: list


@dataclass
class EvaluationSession:
    """One run of the evaluation for one scenario: ``num_questions`` blinded questions on episodes
    ``seed, seed + 1, …``, each showing the policy under every method's weights."""

    runner: object
    board: AnswersBoard
    scenario: object
    methods: dict  # name -> weights (K,)
    num_questions: int = 3
    seed: int = 200
    shuffle_seed: int = 0
    evaluator: str | None = None
    checkpoint_sha256: str | None = None
    shown: EvalQuestion | None = field(init=False, default=None)
    answered: list[dict] = field(init=False, default_factory=list)
    status: str = field(init=False, default="generating")
    error: str | None = field(init=False, default=None)
    progress: Progress = field(init=False, default_factory=Progress)

    def __post_init__(self):
        if len(self.methods) < 2:
            raise ValueError(
                f"an evaluation compares at least 2 methods, got {len(self.methods)}: "
                "finish a flow (demonstrate, compare, instruct) or add weights in evaluate.weights"
            )
        k = self.runner.num_objectives
        for name, w in self.methods.items():
            w = np.asarray(w, dtype=np.float64)
            if w.shape != (k,):
                raise ValueError(f"method {name!r} has {w.size} weights; this policy has K={k}")
        self._rng = np.random.default_rng(self.shuffle_seed)
        self._lock = threading.RLock()
        self._cancelled = threading.Event()
        self._thread: threading.Thread | None = None

    def cancel(self) -> None:
        self._cancelled.set()

    def start(self) -> None:
        self._prepare_in_background()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def _prepare_in_background(self):
        with self._lock:
            self.status = "generating"
        self._thread = threading.Thread(target=self._prepare_next, name="pbrl-evaluate", daemon=True)
        self._thread.start()

    def _prepare_next(self):
        try:
            index = len(self.answered)
            order = list(self.methods)
            self._rng.shuffle(order)
            episode_seed = self.seed + index
            with self._lock:
                self.progress = Progress(0, len(order), f"rolling out question {index + 1}")
            trajectories = []
            for name in order:
                if self._cancelled.is_set():
                    return
                trajectories.append(self.runner.rollout(self.methods[name], episode_seed))
                with self._lock:
                    self.progress.done += 1
            with self._lock:
                self.shown = EvalQuestion(index, episode_seed, order, trajectories)
                self.status = "waiting"
        except Exception as e:  # shown on the page; the answers saved so far are kept
            with self._lock:
                self.status, self.error = "error", f"{type(e).__name__}: {e}"

    def answer(self, question: int, option: int) -> list[dict]:
        """The person picked option ``option`` of question ``question``: append it, then the next question."""
        with self._lock:
            if self.status == "done":
                raise AnswerError(f"the evaluation is finished; its {len(self.answered)} answers are saved")
            if question < len(self.answered):
                raise AnswerError(f"question {question + 1} was already answered; its answer is kept")
            if self.shown is None or self.shown.index != question:
                raise AnswerError(f"question {question + 1} is not on the page yet (status: {self.status})")
            q = self.shown
            if not 0 <= option < len(q.order):
                raise AnswerError(f"option {option} does not exist; question {question + 1} shows {len(q.order)}")
            row = {
                "time": datetime.now(UTC).replace(microsecond=0).isoformat(),
                "evaluator": self.evaluator or "",
                "scenario": self.scenario.key,
                "question": q.index,
                "episode_seed": q.episode_seed,
                "shown": ";".join(q.order),
                "chosen": q.order[option],
                "position": option,
                "checkpoint_sha256": self.checkpoint_sha256 or "",
                "weights": json.dumps({m: np.round(np.asarray(self.methods[m], float), 6).tolist() for m in q.order}),
            }
            table = self.board.append(row)  # on disk before the answer counts
            self.answered.append({**row, "sub_rewards": [t.sub_rewards.tolist() for t in q.trajectories]})
            self.shown = None
            if len(self.answered) >= self.num_questions:
                self.status = "done"
            else:
                self._prepare_in_background()
            return table
