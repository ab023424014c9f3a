"""People's preference labels on the episodes of a recorded dataset: the labels file (``labels=``).

A team records episodes once (``pbrl record`` → an MCAP dataset, :mod:`pbrl.data`); people label
pairs or groups of those episodes later; ``pbrl infer method=pairwise|group dataset=… labels=…``
infers their reward weights from the episodes' summed sub-rewards (read from the dataset's
episode summaries, no image decoded). The format (``docs/mcap_format.md``, "Labels files"):

JSON, one object::

    {"format": "pbrl-labels", "version": 1,
     "task": "objectnav",
     "objectives": ["time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety"],
     "dataset": {"file": "episodes.mcap", "fingerprint": "sha256:…"},         # optional
     "queries": [
       {"first": [3], "second": [7], "label": "first", "labeller": "ana", "time": "2026-12-15T07:00:00Z"},
       {"first": [1, 4], "second": [2, 9], "label": "skip"}]}

or JSONL (``.jsonl``): the same object without ``queries`` on the first line, then one query
object per line (a labelling front end can append a line per answer).

* ``first`` / ``second``: the episode ids on each side – one id for a pairwise query, the M ids of
  a group for a group query (pair j of a group query is (first[j], second[j])). An id is the
  episode's index in the file (``episode`` of ``/episode/start``); for a dataset of several files,
  ``"<file name>:<index>"`` (also accepted for one file).
* ``label``: ``first`` (the first side is preferred), ``second`` or ``skip`` (cannot tell).
* ``labeller`` (string) and ``time`` (ISO 8601), both optional. Queries without a labeller belong
  to one anonymous labeller.
* ``dataset.fingerprint``: SHA-256 over the ids and summed sub-rewards of the episodes the file
  refers to (:func:`dataset_fingerprint`); written by :func:`write_labels_file`, it lets a reader
  refuse labels made on another dataset, and stays valid when the dataset grows.

Every problem is a :class:`LabelsFileError` (a ``ValueError``) whose message names it: unknown
format or version, task or objectives (K) differing from the dataset, an episode id not in the
dataset, a duplicate query (the same two sides, in either order, by the same labeller), an unknown
label value, sides of unequal size, an id on both sides, a bad time.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np

from pbrl.preferences.comparisons import PREFER_FIRST, PREFER_SECOND, SKIP, GroupComparisons, PairwiseComparisons

FORMAT, VERSION = "pbrl-labels", 1
LABEL_VALUES = {"first": PREFER_FIRST, "second": PREFER_SECOND, "skip": SKIP}
LABEL_NAMES = {v: k for k, v in LABEL_VALUES.items()}
_QUERY_KEYS = {"first", "second", "label", "labeller", "time"}


class LabelsFileError(ValueError):
    """A labels file that cannot be used with this dataset (the message says why)."""


# ----------------------------------------------------------------------------- the file
@dataclass(frozen=True)
class LabelledQuery:
    """One answered query: the episode ids of both sides, the label (1 / 0 / −1), who and when."""

    first: tuple[str, ...]
    second: tuple[str, ...]
    label: int
    labeller: str | None = None
    time: str | None = None

    def key(self) -> tuple:
        """What makes two queries the same: the labeller and the two sides as sets, unordered."""
        return (self.labeller, frozenset((frozenset(self.first), frozenset(self.second))))

    def as_json(self) -> dict:
        out = {
            "first": [_json_id(i) for i in self.first],
            "second": [_json_id(i) for i in self.second],
            "label": LABEL_NAMES[self.label],
        }
        if self.labeller is not None:
            out["labeller"] = self.labeller
        if self.time is not None:
            out["time"] = self.time
        return out


@dataclass(frozen=True)
class LabelsFile:
    """A parsed labels file (ids normalised to strings: ``"3"`` or ``"file.mcap:3"``)."""

    path: Path | None
    task: str
    objectives: tuple[str, ...]
    queries: tuple[LabelledQuery, ...]
    dataset: dict = field(default_factory=dict)

    @property
    def group_size(self) -> int:
        return len(self.queries[0].first) if self.queries else 0

    @property
    def labellers(self) -> list[str | None]:
        """Distinct labellers in order of first appearance (None: queries without one)."""
        return list(dict.fromkeys(q.labeller for q in self.queries))

    def episode_ids(self) -> list[str]:
        return sorted({i for q in self.queries for i in (*q.first, *q.second)}, key=_id_sort_key)


def _json_id(i: str):
    return int(i) if i.isdigit() else i


def _id_sort_key(i: str):
    name, _, idx = i.rpartition(":")
    return (name, int(idx) if idx.isdigit() else -1, i)


def _where(path, n: int | None = None) -> str:
    name = str(path) if path is not None else "labels"
    return name if n is None else f"{name}: query {n}"


def _parse_id(x, where: str) -> str:
    if isinstance(x, bool) or not isinstance(x, (int, str)):
        raise LabelsFileError(f"{where}: episode id {x!r} is neither an episode index nor '<file>:<index>'")
    if isinstance(x, int):
        if x < 0:
            raise LabelsFileError(f"{where}: episode id {x} is negative")
        return str(x)
    s = x.strip()
    name, sep, idx = s.rpartition(":")
    if (s.isdigit()) or (sep and name and idx.isdigit()):
        return str(int(s)) if s.isdigit() else f"{name}:{int(idx)}"
    raise LabelsFileError(f"{where}: episode id {x!r} is neither an episode index nor '<file>:<index>'")


def _parse_side(x, where: str, side: str) -> tuple[str, ...]:
    items = x if isinstance(x, list) else [x]
    if not items:
        raise LabelsFileError(f"{where}: '{side}' lists no episode")
    return tuple(_parse_id(i, f"{where} ('{side}')") for i in items)


def _parse_query(q, path, n: int) -> LabelledQuery:
    where = _where(path, n)
    if not isinstance(q, dict):
        raise LabelsFileError(f"{where} is a {type(q).__name__}, not an object with first, second and label")
    missing = [k for k in ("first", "second", "label") if k not in q]
    if missing:
        raise LabelsFileError(f"{where} has no {' and no '.join(repr(m) for m in missing)}")
    unknown = sorted(set(q) - _QUERY_KEYS)
    if unknown:
        raise LabelsFileError(f"{where} has unknown key(s) {unknown}; a query has {sorted(_QUERY_KEYS)}")
    first, second = _parse_side(q["first"], where, "first"), _parse_side(q["second"], where, "second")
    if len(first) != len(second):
        raise LabelsFileError(
            f"{where}: the sides have {len(first)} and {len(second)} episodes; "
            "a group query pairs the j-th episodes of both sides"
        )
    for side, ids in (("first", first), ("second", second)):
        if len(set(ids)) != len(ids):
            raise LabelsFileError(f"{where}: '{side}' lists an episode twice ({list(ids)})")
    both = sorted(set(first) & set(second), key=_id_sort_key)
    if both:
        raise LabelsFileError(f"{where}: episode {both[0]} is on both sides")
    label = q["label"]
    if not isinstance(label, str) or label not in LABEL_VALUES:
        raise LabelsFileError(f"{where}: unknown label {label!r}; use one of {', '.join(LABEL_VALUES)}")
    labeller = q.get("labeller")
    if labeller is not None and (not isinstance(labeller, str) or not labeller.strip()):
        raise LabelsFileError(f"{where}: labeller {labeller!r} must be a non-empty string")
    time = q.get("time")
    if time is not None:
        try:
            datetime.fromisoformat(str(time))
        except ValueError:
            raise LabelsFileError(f"{where}: time {time!r} is not an ISO 8601 date and time") from None
    return LabelledQuery(first, second, LABEL_VALUES[label], labeller, None if time is None else str(time))


def parse_labels(record: dict, path: str | Path | None = None) -> LabelsFile:
    """Check a labels record (the parsed JSON, see the module docstring) and return it parsed."""
    where = _where(path)
    if not isinstance(record, dict):
        raise LabelsFileError(f"{where} holds a {type(record).__name__}, not a labels object")
    if record.get("format") != FORMAT:
        raise LabelsFileError(
            f"{where} is not a pbrl labels file (format {record.get('format')!r}, expected {FORMAT!r})"
        )
    if record.get("version") != VERSION:
        raise LabelsFileError(f"{where} has labels format version {record.get('version')!r}; this pbrl reads {VERSION}")
    task, objectives = record.get("task"), record.get("objectives")
    if not isinstance(task, str) or not task:
        raise LabelsFileError(f"{where} names no task")
    if not isinstance(objectives, list) or not objectives or not all(isinstance(o, str) for o in objectives):
        raise LabelsFileError(f"{where} has no list of objective names ('objectives')")
    dataset = record.get("dataset") or {}
    if not isinstance(dataset, dict):
        raise LabelsFileError(f"{where}: 'dataset' must be an object (file, fingerprint)")
    raw = record.get("queries")
    if not isinstance(raw, list) or not raw:
        raise LabelsFileError(f"{where} holds no queries")
    queries = tuple(_parse_query(q, path, n) for n, q in enumerate(raw))
    sizes = sorted({len(q.first) for q in queries})
    if len(sizes) > 1:
        raise LabelsFileError(f"{where} mixes group sizes {sizes}; one labels file holds queries of one size M")
    seen: dict[tuple, int] = {}
    for n, q in enumerate(queries):
        k = q.key()
        if k in seen:
            who = "" if q.labeller is None else f" by labeller {q.labeller!r}"
            raise LabelsFileError(
                f"{where}: query {n} repeats query {seen[k]} (episodes {list(q.first)} vs {list(q.second)}){who}"
            )
        seen[k] = n
    return LabelsFile(None if path is None else Path(path), task, tuple(objectives), queries, dict(dataset))


def read_labels_file(path: str | Path) -> LabelsFile:
    """Read and check a ``.json`` or ``.jsonl`` labels file (format: module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise LabelsFileError(f"no labels file at {p}")
    text = p.read_text(encoding="utf-8")
    try:
        if p.suffix == ".jsonl":
            lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip()]
            if not lines:
                raise LabelsFileError(f"{p} is empty")
            record = json.loads(lines[0][1])
            if isinstance(record, dict):
                if "queries" in record:
                    raise LabelsFileError(
                        f"{p}: a .jsonl labels file has its queries on their own lines, not in the header line"
                    )
                queries = []
                for no, ln in lines[1:]:
                    try:
                        queries.append(json.loads(ln))
                    except json.JSONDecodeError as e:
                        raise LabelsFileError(f"{p}: line {no} is not JSON ({e.msg})") from None
                record = {**record, "queries": queries}
        else:
            record = json.loads(text)
    except json.JSONDecodeError as e:
        raise LabelsFileError(f"{p} is not JSON ({e.msg} at line {e.lineno})") from None
    return parse_labels(record, p)


def write_labels_file(
    path: str | Path, *, task: str, objectives, queries, dataset: DatasetEpisodes | None = None, overwrite: bool = False
) -> Path:
    """Write a labels file (``.json``, or ``.jsonl`` by suffix) atomically; with ``dataset``, its
    file name and the fingerprint of the episodes the queries refer to.

    ``queries``: :class:`LabelledQuery` objects or dicts in the file's query format."""
    p = Path(path)
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    qs = [q.as_json() if isinstance(q, LabelledQuery) else dict(q) for q in queries]
    header = {"format": FORMAT, "version": VERSION, "task": task, "objectives": list(objectives)}
    parsed = parse_labels({**header, "queries": qs}, p)  # never write a file we would refuse to read
    if dataset is not None:
        resolved = [dataset.resolve(i, p) for i in parsed.episode_ids()]
        header["dataset"] = {"file": dataset.name, "fingerprint": dataset.fingerprint(resolved)}
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    if p.suffix == ".jsonl":
        tmp.write_text("\n".join(json.dumps(x) for x in [header, *qs]) + "\n", encoding="utf-8")
    else:
        tmp.write_text(json.dumps({**header, "queries": qs}, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, p)
    return p


# ----------------------------------------------------------------------------- the dataset side
@dataclass
class DatasetEpisodes:
    """The summed sub-rewards of every complete episode of an MCAP dataset, by episode id.

    Read from the episode summary records only (:meth:`pbrl.data.EpisodeDataset.summaries`).
    ``warnings`` holds the reader's messages (e.g. a truncated file: its complete episodes are used).
    """

    files: list[Path]
    task: str
    objectives: tuple[str, ...]
    sub_rewards: dict[str, np.ndarray]  # "file.mcap:3" -> (K,)
    reward_weights: dict[str, np.ndarray]
    info: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.files[0].name if len(self.files) == 1 else ",".join(f.name for f in self.files)

    @classmethod
    def read(cls, path: str | Path) -> DatasetEpisodes:
        from pbrl.data import DatasetFormatError, DatasetMismatchError, EpisodeDataset, read_dataset_info

        try:
            ds = EpisodeDataset(path, decode_images=False)
            first = read_dataset_info(ds.files[0])
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                rows = list(ds.summaries())
        except (DatasetFormatError, DatasetMismatchError, FileNotFoundError) as e:
            raise LabelsFileError(f"dataset {path}: {e}") from None
        sub, weights = {}, {}
        for td in rows:
            key = f"{ds.files[int(td['file_index'])].name}:{int(td['episode'])}"
            sub[key] = td["sub_rewards"].numpy().astype(np.float64)
            weights[key] = td["reward_weights"].numpy().astype(np.float64)
        info = {"file_count": len(ds.files), "episodes": len(rows)}
        for k in ("policy", "checkpoint"):
            if k in first.extra:
                info[k] = first.extra[k] if k == "policy" else json.loads(first.extra[k])
        return cls(
            list(ds.files), first.task, tuple(first.objectives), sub, weights, info, [str(w.message) for w in caught]
        )

    def resolve(self, episode_id: str, labels_path=None) -> str:
        """The dataset key of an id of a labels file ("3" → "<the file>:3"), or a LabelsFileError."""
        if ":" in episode_id:
            key = episode_id
        elif len(self.files) == 1:
            key = f"{self.files[0].name}:{episode_id}"
        else:
            raise LabelsFileError(
                f"{_where(labels_path)}: episode id {episode_id} is ambiguous in a dataset of "
                f"{len(self.files)} files; write it as '<file name>:{episode_id}'"
            )
        if key not in self.sub_rewards:
            n = len(self.sub_rewards)
            hint = f" ({'; '.join(self.warnings)})" if self.warnings else ""
            raise LabelsFileError(
                f"{_where(labels_path)}: episode {episode_id} is not in dataset {self.name} "
                f"({n} complete episode(s){hint})"
            )
        return key

    def fingerprint(self, keys) -> str:
        """SHA-256 over the ids (index within their file) and summed sub-rewards of ``keys``."""
        h = hashlib.sha256()
        for key in sorted(keys, key=_id_sort_key):
            idx = key.rpartition(":")[2] if len(self.files) == 1 else key
            h.update(f"{idx}={','.join(repr(float(x)) for x in self.sub_rewards[key])};".encode())
        return "sha256:" + h.hexdigest()


def check_against_dataset(labels: LabelsFile, dataset: DatasetEpisodes) -> list[list[tuple[str, str]]]:
    """Refuse labels that do not belong to ``dataset``; return each query's resolved (first, second) keys."""
    where = _where(labels.path)
    if labels.task != dataset.task:
        raise LabelsFileError(
            f"{where} is for task {labels.task!r} but dataset {dataset.name} records {dataset.task!r}"
        )
    if tuple(labels.objectives) != tuple(dataset.objectives):
        raise LabelsFileError(
            f"{where} has K={len(labels.objectives)} objectives {list(labels.objectives)} but "
            f"dataset {dataset.name} has K={len(dataset.objectives)} {list(dataset.objectives)}"
        )
    keys = {i: dataset.resolve(i, labels.path) for i in labels.episode_ids()}
    fp = labels.dataset.get("fingerprint")
    if fp is not None and fp != dataset.fingerprint(keys.values()):
        made_on = labels.dataset.get("file", "another dataset")
        raise LabelsFileError(
            f"{where} was made on another dataset ({made_on}): the summed sub-rewards of its "
            f"{len(keys)} episode(s) differ from those in {dataset.name}"
        )
    return [[(keys[a], keys[b]) for a, b in zip(q.first, q.second)] for q in labels.queries]


def comparisons_from_labels(
    labels: LabelsFile, dataset: DatasetEpisodes, method: str, *, labeller: str | None | type = ...
) -> PairwiseComparisons | GroupComparisons:
    """The labelled queries (all, or those of one ``labeller``) as the comparison set of ``method``.

    ``method="pairwise"`` needs one episode per side; ``"group"`` takes any M (M = 1 included)."""
    pairs = check_against_dataset(labels, dataset)
    if method == "pairwise" and labels.group_size != 1:
        raise LabelsFileError(
            f"{_where(labels.path)} holds group queries of M={labels.group_size} episodes per "
            "side; use method=group (method=pairwise takes one episode per side)"
        )
    if method not in ("pairwise", "group"):
        raise ValueError(f"labels give pairwise or group comparisons, not {method!r}")
    rows = [(q, p) for q, p in zip(labels.queries, pairs) if labeller is ... or q.labeller == labeller]
    if not rows:
        raise LabelsFileError(f"{_where(labels.path)} has no query by labeller {labeller!r}")
    r1 = np.array([[dataset.sub_rewards[a] for a, _ in p] for _, p in rows])
    r2 = np.array([[dataset.sub_rewards[b] for _, b in p] for _, p in rows])
    y = np.array([q.label for q, _ in rows], dtype=np.int64)
    objectives = tuple(dataset.objectives)
    if method == "pairwise":
        return PairwiseComparisons(r1[:, 0], r2[:, 0], y, objectives)
    return GroupComparisons(r1, r2, y, None, objectives)
