"""Label the episodes of a recorded dataset in the browser: ``pbrl serve dataset=<episodes.mcap>``.

The Compare tab then shows pairs (M = 1) or groups (M > 1) of the dataset's own episodes instead of
live rollouts: their camera frames as GIFs (when the file has them) and their paths on the house
map. Each answer is written at once to a labels file (format ``pbrl-labels`` v1,
:mod:`pbrl.preferences.labels_file`), the same file ``pbrl infer method=pairwise|group dataset=…
labels=…`` reads; an existing file is continued (its queries, by anyone, are kept and not asked
again). The next query is drawn at random among episodes not yet compared that way, or – with
active queries – the most informative one under the current posterior
(:func:`pbrl.preferences.dataset_queries.suggest_queries`).
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from pbrl.preferences.labels_file import (
    LABEL_VALUES,
    DatasetEpisodes,
    LabelledQuery,
    LabelsFile,
    LabelsFileError,
    check_against_dataset,
    comparisons_from_labels,
    read_labels_file,
    write_labels_file,
)
from pbrl.serve.comparison import AnswerError, Progress, continue_or_finish

CHOICE_LABELS = {"left": "first", "right": "second", "cant_tell": "skip"}
VIEW_LABELS = {v: k for k, v in CHOICE_LABELS.items()}


@dataclass
class LabellingSource:
    """The dataset being labelled and the labels file the answers go to, both checked against each other."""

    dataset: DatasetEpisodes
    labels_path: Path
    existing: LabelsFile | None
    labeller: str | None = None

    @property
    def queries(self) -> list[LabelledQuery]:
        return list(self.existing.queries) if self.existing is not None else []


def default_labels_path(data_dir, dataset_path) -> Path:
    """``<data_dir>/labels/<dataset stem>.labels.json``: where answers go without ``labels=``."""
    stem = Path(str(dataset_path)).expanduser().stem or "dataset"
    return Path(str(data_dir)).expanduser() / "labels" / f"{stem}.labels.json"


def open_labelling_source(dataset_path, labels_path, labeller=None) -> LabellingSource:
    """Read the dataset's episode summaries and, if ``labels_path`` exists, its labels; refuse a pair
    that does not fit (another task or K, an episode not in the dataset, another dataset's fingerprint)
    with a :class:`LabelsFileError` naming the file. Nothing is written."""
    if labeller is not None and (not isinstance(labeller, str) or not labeller.strip()):
        raise LabelsFileError(f"labeller must be a non-empty name, got {labeller!r}")
    dataset = DatasetEpisodes.read(dataset_path)
    if len(dataset.sub_rewards) < 2:
        raise LabelsFileError(
            f"dataset {dataset_path} has {len(dataset.sub_rewards)} complete episode(s); labelling needs at least 2"
        )
    path = Path(str(labels_path)).expanduser()
    existing = None
    if path.exists():
        if path.suffix not in (".json", ".jsonl"):
            raise LabelsFileError(f"labels file {path} must end in .json or .jsonl")
        existing = read_labels_file(path)
        check_against_dataset(existing, dataset)
    elif path.suffix not in (".json", ".jsonl"):
        raise LabelsFileError(f"labels={path} must end in .json or .jsonl")
    return LabellingSource(dataset, path, existing, labeller)


class EpisodeViews:
    """What the page shows of a dataset episode (GIF of its camera frames, path on the map, sub-returns),
    made once per episode: frames decoded from the file (only that episode's chunks), the GIF cached in
    the data folder, the last ``cache_size`` views kept in memory."""

    def __init__(self, dataset: DatasetEpisodes, folder, house_map, cache_size: int = 64):
        from pbrl.data import EpisodeDataset

        self.dataset = dataset
        self.reader = EpisodeDataset(dataset.files, task=dataset.task, objectives=list(dataset.objectives))
        self.folder = folder
        self.house_map = house_map
        self.cache_size = int(cache_size)
        self._cache: OrderedDict[str, dict] = OrderedDict()
        self._lock = threading.Lock()
        stamp = "|".join(f"{f.resolve()}:{f.stat().st_size}:{f.stat().st_mtime_ns}" for f in dataset.files)
        self._tag = hashlib.sha1(stamp.encode()).hexdigest()[:12]

    def view(self, key: str) -> dict:
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
        v = self._make(key)
        with self._lock:
            self._cache[key] = v
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return v

    def _make(self, key: str) -> dict:
        from pbrl.serve.media import save_episode_gif

        name, _, idx = key.rpartition(":")
        file_index = [f.name for f in self.dataset.files].index(name)
        ep = self.reader.episode(int(idx), file_index)
        info = ep.get_non_tensor("episode_info")
        pose = np.concatenate([ep["pose"].numpy(), ep["next", "pose"][-1:].numpy()])
        gif = None
        if "rgb" in ep.keys():  # noqa: SIM118 (a TensorDict: keys() is its key view)
            gif = f"cache/dataset/{self._tag}-{file_index}-{int(idx)}.gif"
            path = self.folder.resolve(gif)
            if not path.exists():
                frames = np.concatenate([ep["rgb"].numpy(), ep["next", "rgb"][-1:].numpy()])
                save_episode_gif(frames, path)
            gif = f"/data/{gif}"
        return {
            "gif": gif,
            "path": pose[:, :2].astype(float).tolist(),
            "map": self.house_map(info.get("house")),
            "sub_rewards": dict(zip(self.dataset.objectives, self.dataset.sub_rewards[key].tolist())),
            "steps": len(ep),
            "goal": info.get("target"),
            "episode": key,
            "weights": self.dataset.reward_weights[key].tolist(),
            "metrics": {k: float(v) for k, v in info["summary"].get("metrics", {}).items()},
        }


def _now() -> str:
    return datetime.now(UTC).replace(microsecond=0).isoformat()


@dataclass
class ShownDatasetQuery:
    index: int
    first: tuple[str, ...]  # dataset keys ("file.mcap:3")
    second: tuple[str, ...]
    information: float | None = None


@dataclass
class DatasetLabelSession:
    """One person labelling a dataset's episodes: the Compare tab's session when serving ``dataset=``.

    Holds every query of the labels file (everyone's: they are written back with each answer) and
    counts, refits and stops on this ``labeller``'s answers of group size ``group_size``."""

    source: LabellingSource
    learner_factory: object  # group_size -> a PairwiseLearner (M = 1) or GroupComparisonLearner
    group_size: int = 1
    num_queries: int = 10
    active: bool = False
    stop_std: float = 0.05
    min_information: float = 0.01
    seed: int = 0
    queries: list[LabelledQuery] = field(init=False)
    shown: ShownDatasetQuery | None = field(init=False, default=None)
    estimate: object = field(init=False, default=None)
    estimates: list[dict] = field(init=False, default_factory=list)
    status: str = field(init=False, default="generating")
    stop_reason: str | None = field(init=False, default=None)
    error: str | None = field(init=False, default=None)
    progress: Progress = field(init=False, default_factory=Progress)

    def __post_init__(self):
        ds = self.source.dataset
        self.queries = self.source.queries
        sizes = {len(q.first) for q in self.queries}
        if sizes and sizes != {self.group_size}:
            raise ValueError(
                f"labels file {self.source.labels_path} holds queries of M={sizes.pop()} episodes per "
                f"side and one labels file holds one M: start with M={len(self.queries[0].first)}, "
                "or serve with another labels= file"
            )
        if len(ds.sub_rewards) < 2 * self.group_size:
            raise ValueError(
                f"dataset {ds.name} has {len(ds.sub_rewards)} complete episodes; M={self.group_size} "
                f"per side needs {2 * self.group_size}"
            )
        self.method = "pairwise" if self.group_size == 1 else "group"
        self.learner = self.learner_factory(self.group_size)
        self.keys = sorted(ds.sub_rewards)
        self._rng = np.random.default_rng(self.seed)
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._cancelled = threading.Event()

    # ------------------------------------------------------------------ helpers
    def _key(self, i: str) -> str:
        return self.source.dataset.resolve(i, self.source.labels_path)

    def _short(self, key: str) -> str:
        return key.rpartition(":")[2] if len(self.source.dataset.files) == 1 else key

    def _asked(self) -> set:
        return {
            frozenset((frozenset(map(self._key, q.first)), frozenset(map(self._key, q.second)))) for q in self.queries
        }

    def mine(self) -> list[LabelledQuery]:
        return [q for q in self.queries if q.labeller == self.source.labeller]

    def _labels(self, queries) -> LabelsFile:
        ds = self.source.dataset
        return LabelsFile(self.source.labels_path, ds.task, tuple(ds.objectives), tuple(queries))

    @property
    def labels(self) -> list[str]:
        return [VIEW_LABELS[{1: "first", 0: "second", -1: "skip"}[q.label]] for q in self.mine()]

    # ------------------------------------------------------------------ rounds
    def start(self) -> None:
        with self._lock:
            self.estimate = self._fit()
            n = len(self.mine())
            if n >= self.num_queries:
                self._finish(f"{n} answers in {self.source.labels_path.name}, the set number N = {self.num_queries}")
                return
        self._prepare_in_background()

    def cancel(self) -> None:
        self._cancelled.set()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def _prepare_in_background(self):
        with self._lock:
            self.status = "generating"
            self.progress = Progress(0, 1, "choosing the next query among the dataset's episodes")
        self._thread = threading.Thread(target=self._prepare_next, name="pbrl-label", daemon=True)
        self._thread.start()

    def _random_query(self, asked: set):
        m = self.group_size
        for _ in range(200):
            pick = self._rng.choice(len(self.keys), 2 * m, replace=False)
            a, b = tuple(self.keys[i] for i in pick[:m]), tuple(self.keys[i] for i in pick[m:])
            if frozenset((frozenset(a), frozenset(b))) not in asked:
                return a, b, None
        return None

    def _active_query(self, asked: set):
        from pbrl.preferences.dataset_queries import suggest_queries

        mine = self.mine()
        others = len(self.queries) - len(mine)
        found = suggest_queries(
            self.source.dataset,
            self._labels(mine) if mine else None,
            self.method,
            num=others + 1,
            group_size=self.group_size,
            learner=self.learner,
            seed=self.seed + len(mine),
        )
        ds = self.source.dataset
        for q in found:
            a = tuple(ds.resolve(str(i)) for i in q["first"])
            b = tuple(ds.resolve(str(i)) for i in q["second"])
            if frozenset((frozenset(a), frozenset(b))) not in asked:
                return a, b, float(q["information"])
        return None

    def _prepare_next(self):
        try:
            with self._lock:
                asked = self._asked()
                use_active = self.active and len(self.mine()) > 0
            chosen = self._active_query(asked) if use_active else self._random_query(asked)
            with self._lock:
                if self._cancelled.is_set():
                    return
                if chosen is None:
                    self._finish("every query the dataset offers has been asked")
                    return
                a, b, information = chosen
                if use_active and information is not None and information < self.min_information:
                    self._finish(
                        f"no query on the dataset is expected to tell more than {self.min_information} "
                        f"nats about w (best {information:.4f})"
                    )
                    return
                self.shown = ShownDatasetQuery(len(self.mine()), a, b, information)
                self.progress = Progress(1, 1, "")
                self.status = "waiting"
        except Exception as e:  # shown on the page; the labels saved so far are kept
            with self._lock:
                self.status, self.error = "error", f"{type(e).__name__}: {e}"

    def _finish(self, reason: str):
        self.status, self.stop_reason, self.shown = "done", reason, None

    # ------------------------------------------------------------------ answers
    def answer(self, query_index: int, choice: str):
        """Record the label, write the labels file (atomically; on failure the answer is not taken), refit."""
        if choice not in CHOICE_LABELS:
            raise AnswerError(f"unknown choice {choice!r}; choose one of {sorted(CHOICE_LABELS)}")
        with self._lock:
            n = len(self.mine())
            if self.status == "done":
                raise AnswerError(f"the labelling session is finished ({self.stop_reason}); its {n} answers are kept")
            if query_index < n:
                raise AnswerError(
                    f"query {query_index + 1} was already answered; its answer is kept ({n} answers so far)"
                )
            if self.shown is None or self.shown.index != query_index:
                raise AnswerError(f"query {query_index + 1} is not on the page yet (status: {self.status})")
            s = self.shown
            q = LabelledQuery(
                tuple(map(self._short, s.first)),
                tuple(map(self._short, s.second)),
                LABEL_VALUES[CHOICE_LABELS[choice]],
                self.source.labeller,
                _now(),
            )
            self.save(self.queries + [q])
            self.queries.append(q)
            self.shown = None
            self.estimate = self._fit()
            continue_or_finish(self, n + 1)
            return self.estimate

    def save(self, queries) -> Path:
        ds = self.source.dataset
        return write_labels_file(
            self.source.labels_path, task=ds.task, objectives=ds.objectives, queries=queries, dataset=ds, overwrite=True
        )

    def _fit(self):
        mine = self.mine()
        if not mine:
            return None
        data = comparisons_from_labels(self._labels(mine), self.source.dataset, self.method)
        if data.num_labelled == 0 and not getattr(self.learner, "informative_skips", False):
            return None
        est = self.learner.fit(data)
        self.estimates.append(
            {
                "num_answers": len(mine),
                "weights": est.weights.tolist(),
                "std": None if est.std is None else est.std.tolist(),
            }
        )
        return est
