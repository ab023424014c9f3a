"""Read pbrl episode datasets (MCAP files written by :class:`~pbrl.data.mcap_writer.EpisodeRecorder`).

:class:`EpisodeDataset` streams one or many files (or a directory of them) and yields episodes
lazily, one ``[T]`` TensorDict at a time in the keys of a TorchRL rollout, so a data set of
thousands of episodes is never held in memory. :meth:`EpisodeDataset.summaries` is the cheap path
for the preference learners: it reads only the per-episode summary records (summed sub-rewards,
reward weights, metrics) that lie between chunks, and decompresses and decodes nothing else.

Files are read sequentially record by record, so a file whose writer was killed (no summary
section, a chunk cut in half) reads up to its last complete chunk; the reader then warns with
:class:`TruncatedFileWarning`, naming the file, the byte offset and the episode it stopped at.
A file that is not MCAP, not a pbrl dataset, or of another task / K than asked for raises
:class:`DatasetFormatError` / :class:`DatasetMismatchError`.
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.exceptions import EndOfFile
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk
from tensordict import TensorDict
from torch.utils.data import IterableDataset

from pbrl.data import mcap_layout as L

__all__ = [
    "EpisodeDataset",
    "DatasetFormatError",
    "DatasetMismatchError",
    "TruncatedFileWarning",
    "DatasetInfo",
    "read_dataset_info",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"


class DatasetFormatError(ValueError):
    """The file is not MCAP, or not a pbrl episode dataset, or of an unsupported format version."""


class DatasetMismatchError(ValueError):
    """The file records another task / number of objectives / objectives than requested."""


#: a chunk claiming more than this uncompressed is damaged or hostile (the writer's chunks are ~1 MiB)
MAX_CHUNK_BYTES = 1 << 30


class _malformed:
    """Turn what a crafted or damaged record raises while being parsed (missing keys, wrong types, bad
    JSON or protobuf) into one :class:`DatasetFormatError` naming the file and the record."""

    def __init__(self, where: str):
        self.where = where

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None or issubclass(exc_type, (DatasetFormatError, DatasetMismatchError)):
            return False
        if (
            issubclass(
                exc_type,
                (
                    KeyError,
                    IndexError,
                    TypeError,
                    ValueError,
                    AttributeError,
                    OverflowError,
                    RuntimeError,
                    RecursionError,
                ),
            )
            or exc_type.__name__ == "DecodeError"
        ):
            detail = f"missing field {exc}" if issubclass(exc_type, KeyError) else f"{exc_type.__name__}: {exc}"
            raise DatasetFormatError(
                f"{self.where} is malformed ({detail[:300]}); the file is damaged or not written by pbrl"
            ) from None
        return False


def _check_types(where: str, **values) -> None:
    for name, (value, kind) in values.items():
        ok = (
            isinstance(value, kind)
            if kind is not list
            else (isinstance(value, list) and all(isinstance(x, str) for x in value))
        )
        if not ok:
            what = "a list of strings" if kind is list else kind.__name__
            raise DatasetFormatError(f"{where}: {name} must be {what}, got {type(value).__name__}")


class TruncatedFileWarning(UserWarning):
    """A file ended mid-record (its writer was killed): read up to its last complete chunk."""


@dataclass
class DatasetInfo:
    """The file-level ``pbrl.dataset`` record."""

    path: Path
    task: str
    objectives: list[str]
    actions: list[str]
    format_version: int
    extra: dict[str, str] = field(default_factory=dict)

    @property
    def num_objectives(self) -> int:
        return len(self.objectives)

    @classmethod
    def from_record(cls, path: Path, data: dict[str, str]) -> DatasetInfo:
        if data.get("format") != L.FORMAT:
            raise DatasetFormatError(
                f"{path}: its '{L.DATASET_RECORD}' record has format {data.get('format')!r}, expected {L.FORMAT!r}"
            )
        where = f"{path}: the '{L.DATASET_RECORD}' record"
        with _malformed(where):
            version = int(data.get("format_version", "0"))
            if version > L.FORMAT_VERSION:
                raise DatasetFormatError(
                    f"{path}: format version {version} is newer than this reader "
                    f"(reads up to {L.FORMAT_VERSION}); update pbrl"
                )
            known = {"format", "format_version", "task", "objectives", "actions", "num_objectives"}
            task, objectives, actions = data["task"], json.loads(data["objectives"]), json.loads(data["actions"])
        _check_types(where, task=(task, str), objectives=(objectives, list), actions=(actions, list))
        if not objectives:
            raise DatasetFormatError(f"{where}: no objectives")
        return cls(path, task, objectives, actions, version, {k: v for k, v in data.items() if k not in known})


def read_dataset_info(path: str | Path) -> DatasetInfo:
    """The task, objectives and format of one file (reads only its first records)."""
    for kind, value in _Records(Path(path), decode_chunks=False, use_index=False):
        if kind == "info":
            return value
    raise DatasetFormatError(f"{path}: no '{L.DATASET_RECORD}' record (truncated before it, or not a pbrl dataset)")


class _Records:
    """Iterate a file's records in file order as (kind, value): ``("info", DatasetInfo)``,
    ``("message", (topic, bytes))`` when ``decode_chunks``, ``("episode", dict)`` for summary records;
    on a cut-off file, stop and keep ``truncated_at`` / ``size``. Without ``decode_chunks`` and with
    ``use_index``, a complete file's metadata records are read through its index (chunks not read)."""

    def __init__(self, path: Path, decode_chunks: bool, use_index: bool = True):
        self.path, self.decode_chunks, self.use_index = path, decode_chunks, use_index
        self.truncated_at: int | None = None
        self.size = 0
        self.error = ""

    def __iter__(self) -> Iterator[tuple[str, object]]:
        path = self.path
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such file")
        self.size = os.path.getsize(path)
        with open(path, "rb") as f:
            magic = f.read(len(MCAP_MAGIC))
            if magic != MCAP_MAGIC:
                raise DatasetFormatError(
                    f"{path} is not an MCAP file (it starts with {magic!r}, MCAP files start with {MCAP_MAGIC!r})"
                )
            if not self.decode_chunks and self.use_index:
                indexed = _indexed_metadata(f)
                if indexed is not None:  # a complete file: seek to its metadata records, skip the chunks
                    for record in indexed:
                        yield from self._metadata(record)
                    return
            f.seek(0)
            topics: dict[int, str] = {}
            info_seen = False
            good = len(MCAP_MAGIC)
            records = StreamReader(f, emit_chunks=True).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    return
                except Exception as e:  # noqa: BLE001 - any failure past the magic is a cut-off or damaged tail
                    self.truncated_at, self.error = good, _describe(e)
                    return
                if isinstance(record, Metadata):
                    info_seen = info_seen or record.name == L.DATASET_RECORD
                    yield from self._metadata(record)
                elif isinstance(record, Chunk) and self.decode_chunks:
                    if not info_seen:
                        raise DatasetFormatError(
                            f"{path} is an MCAP file but not a pbrl episode dataset "
                            f"(no '{L.DATASET_RECORD}' metadata record before its data)"
                        )
                    if not 0 <= record.uncompressed_size <= MAX_CHUNK_BYTES:
                        self.truncated_at, self.error = (
                            good,
                            (
                                f"damaged chunk: it claims {record.uncompressed_size} "
                                f"bytes uncompressed (at most {MAX_CHUNK_BYTES})"
                            ),
                        )
                        return
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception as e:  # noqa: BLE001 - a damaged chunk ends the readable part
                        self.truncated_at, self.error = good, f"damaged chunk: {_describe(e)}"
                        return
                    for r in inner:
                        if isinstance(r, Channel):
                            topics[r.id] = r.topic
                        elif isinstance(r, Message):
                            yield "message", (topics.get(r.channel_id), r.data)
                elif isinstance(record, Channel):
                    topics[record.id] = record.topic
                good = f.tell()

    def _metadata(self, record: Metadata) -> Iterator[tuple[str, object]]:
        if record.name == L.DATASET_RECORD:
            yield "info", DatasetInfo.from_record(self.path, record.metadata)
        elif record.name == L.EPISODE_RECORD:
            with _malformed(f"{self.path}: an '{L.EPISODE_RECORD}' record"):
                summary = json.loads(record.metadata["summary"])
                metadata = json.loads(record.metadata.get("metadata", "{}"))
            if not isinstance(summary, dict):
                raise DatasetFormatError(f"{self.path}: an '{L.EPISODE_RECORD}' record's summary is not an object")
            yield "episode", {"summary": summary, "metadata": metadata}


def _indexed_metadata(f) -> list[Metadata] | None:
    """The metadata records of a file with an intact summary section (via its metadata index), else None."""
    try:
        f.seek(0)
        reader = SeekingReader(f)
        summary = reader.get_summary()
        if summary is None or not summary.metadata_indexes:
            return None
        return list(reader.iter_metadata())
    except Exception:  # noqa: BLE001 - no intact footer/summary (cut-off file): stream it instead
        return None


def _indexed_episode(ds: EpisodeDataset, path: Path, episode: int, file_index: int) -> TensorDict | None:
    """Episode ``episode`` of a complete file through its chunk and metadata indexes; None without them."""
    with open(path, "rb") as f:
        records = _indexed_metadata(f)
        if records is None:
            return None
        info, summary = None, None
        for record in records:
            if record.name == L.DATASET_RECORD:
                info = DatasetInfo.from_record(path, record.metadata)
            elif record.name == L.EPISODE_RECORD and record.metadata.get("episode") == str(episode):
                with _malformed(f"{path}: the '{L.EPISODE_RECORD}' record of episode {episode}"):
                    summary = json.loads(record.metadata["summary"])
                    t0, t1 = int(summary["start_time_ns"]), int(summary["end_time_ns"])
        if info is None:
            raise DatasetFormatError(
                f"{path} is an MCAP file but not a pbrl episode dataset (no '{L.DATASET_RECORD}' metadata record)"
            )
        ds._check(info)
        if summary is None:
            raise KeyError(f"{path} holds no complete episode {episode}")
        f.seek(0)
        builder = None
        # file order (chunks never span two episodes): ties in log time keep the order they were written in
        for _, channel, message in SeekingReader(f).iter_messages(starting_at=t0, ending_at=t1, log_time_order=False):
            topic = channel.topic
            with _malformed(f"{path}: a {topic} message of episode {episode}"):
                if topic == L.EPISODE_START_TOPIC:
                    builder = _EpisodeBuilder(json.loads(message.data), info, ds.decode_images)
                elif topic == L.EPISODE_END_TOPIC and builder is not None:
                    return builder.build(json.loads(message.data), file_index)
                elif builder is not None:
                    builder.add(topic, message.data)
        raise DatasetFormatError(
            f"{path}: episode {episode} has a summary but no complete messages; the file is damaged"
        )


def _describe(e: Exception) -> str:
    if isinstance(e, (EndOfFile, struct.error)):
        return "the file ends inside a record"
    return f"{type(e).__name__}: {e}"


def _quaternion_yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _quaternion_pitch(q) -> float:
    return 2.0 * math.atan2(q.y, q.w)


def decode_image(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def _log_prob(v) -> float:
    return -math.inf if v is None else float(v)


class _EpisodeBuilder:
    """Collects one episode's messages (in file order) and turns them into a rollout TensorDict."""

    def __init__(self, start: dict, info: DatasetInfo, decode_images: bool):
        self.start, self.info, self.decode_images = start, info, decode_images
        self.images: list[bytes] = []
        self.poses: list[list[float]] = []
        self.horizons: list[float] = []
        self.weights: list[tuple[int, list[float]]] = []
        self.actions: list[int] = []
        self.log_probs: list[list[float] | None] = []
        self.action_log_prob: list[float] = []
        self.sub_rewards: list[list[float]] = []
        self.task_reward: list[float] = []
        self.reward: list[float | None] = []

    @property
    def steps(self) -> int:
        return len(self.actions)

    def add(self, topic: str, data: bytes) -> None:
        names = self.info.objectives
        if topic == L.IMAGE_TOPIC:
            from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

            self.images.append(CompressedImage.FromString(data).data if self.decode_images else b"")
        elif topic == L.POSE_TOPIC:
            p = PoseInFrame.FromString(data).pose
            self.poses.append([p.position.x, p.position.y, _quaternion_yaw(p.orientation)])
        elif topic == L.TF_TOPIC:
            tf = FrameTransform.FromString(data)
            if tf.child_frame_id == L.CAMERA_FRAME:
                self.horizons.append(math.degrees(_quaternion_pitch(tf.rotation)))
        elif topic == L.ACTION_TOPIC:
            self.actions.append(int(json.loads(data)["action"]))
        elif topic == L.LOG_PROBS_TOPIC:
            m = json.loads(data)
            self.log_probs.append(
                None if m["log_probs"] is None else [_log_prob(m["log_probs"][a]) for a in self.info.actions]
            )
            self.action_log_prob.append(_log_prob(m["action_log_prob"]))
        elif topic == L.SUB_REWARDS_TOPIC:
            m = json.loads(data)["sub_rewards"]
            self.sub_rewards.append([m[n] for n in names])
        elif topic == L.TASK_REWARD_TOPIC:
            m = json.loads(data)
            self.task_reward.append(m["task_reward"])
            self.reward.append(m["reward"])
        elif topic == L.REWARD_WEIGHTS_TOPIC:
            m = json.loads(data)
            self.weights.append((int(m["step"]), [m["reward_weights"][n] for n in names]))

    def build(self, end: dict, file_index: int) -> TensorDict:
        t = self.steps
        where = f"{self.info.path} episode {end['episode']}"
        for name, got, want in (
            ("poses", len(self.poses), t + 1),
            ("sub_rewards", len(self.sub_rewards), t),
            ("task rewards", len(self.task_reward), t),
            ("camera transforms", len(self.horizons), t + 1),
        ):
            if got != want:
                raise DatasetFormatError(f"{where}: {got} {name} for {t} steps (expected {want}); the file is damaged")
        if t != end["length"]:
            raise DatasetFormatError(f"{where}: {t} actions but the episode end says length {end['length']}")
        pose = torch.tensor([p + [h] for p, h in zip(self.poses, self.horizons)], dtype=torch.float32)
        w = torch.empty(t, len(self.info.objectives), dtype=torch.float32)
        for i, (step, values) in enumerate(self.weights):
            until = self.weights[i + 1][0] if i + 1 < len(self.weights) else t
            w[step:until] = torch.tensor(values, dtype=torch.float32)
        false = torch.zeros(t, 1, dtype=torch.bool)
        done = false.clone()
        done[-1] = True
        nxt = {
            "pose": pose[1:],
            "reward_weights": w.clone(),
            "sub_rewards": torch.tensor(self.sub_rewards, dtype=torch.float32),
            "task_reward": torch.tensor(self.task_reward, dtype=torch.float32)[:, None],
            "done": done,
            "terminated": done & bool(end["terminated"]),
            "truncated": done & bool(end["truncated"]),
        }
        if all(r is not None for r in self.reward):
            nxt["reward"] = torch.tensor(self.reward, dtype=torch.float32)[:, None]
        for k, v in end["metrics"].items():  # valid where done, as in the env
            m = torch.zeros(t, 1)
            m[-1] = v
            nxt[k] = m
        td = {
            "pose": pose[:-1],
            "reward_weights": w,
            "action": torch.tensor(self.actions, dtype=torch.int64),
            "done": false,
            "terminated": false.clone(),
            "truncated": false.clone(),
        }
        if self.start.get("goal") is not None:
            td["goal"] = torch.full((t,), int(self.start["goal"]), dtype=torch.int64)
            nxt["goal"] = td["goal"].clone()
        if self.action_log_prob:
            td["action_log_prob"] = torch.tensor(self.action_log_prob, dtype=torch.float32)
            if all(lp is not None for lp in self.log_probs):
                td["logits"] = torch.tensor(self.log_probs, dtype=torch.float32)
        if self.images and self.decode_images:
            frames = torch.from_numpy(np.stack([decode_image(b) for b in self.images]))
            td["rgb"], nxt["rgb"] = frames[:t], frames[1:]
        out = TensorDict({**td, "next": TensorDict(nxt, batch_size=[t])}, batch_size=[t])
        out.set_non_tensor(
            "episode_info",
            {
                "file": str(self.info.path),
                "file_index": file_index,
                "episode": end["episode"],
                "task": self.start["task"],
                "target": self.start.get("target"),
                "house": self.start.get("house"),
                "metadata": self.start.get("metadata", {}),
                "summary": end,
            },
        )
        return out


def _summary_td(s: dict, names: list[str], file_index: int) -> TensorDict:
    """One episode's summary record as a ``[]`` TensorDict (float64 sums, float32 weights)."""
    return TensorDict(
        {
            "sub_rewards": torch.tensor([s["sub_rewards"][n] for n in names], dtype=torch.float64),
            "reward_weights": torch.tensor([s["reward_weights"][n] for n in names], dtype=torch.float32),
            "task_return": torch.tensor(s["task_return"], dtype=torch.float64),
            "return": torch.tensor(math.nan if s.get("return") is None else s["return"], dtype=torch.float64),
            "length": torch.tensor(s["length"], dtype=torch.int64),
            "terminated": torch.tensor(bool(s["terminated"])),
            "truncated": torch.tensor(bool(s["truncated"])),
            "metrics": TensorDict({k: torch.tensor(v, dtype=torch.float64) for k, v in s["metrics"].items()}, []),
            "episode": torch.tensor(s["episode"], dtype=torch.int64),
            "file_index": torch.tensor(file_index),
        },
        batch_size=[],
    )


class EpisodeDataset(IterableDataset):
    """Episodes of one or more pbrl MCAP files, read lazily.

    Args:
        paths: a file, a directory (its ``*.mcap`` files, sorted), or a list of those.
        task / num_objectives / objectives: what the data must be; a file recording something else
            raises :class:`DatasetMismatchError`. Unset, the first file decides and the others must agree.
        decode_images: decode the camera frames into ``rgb`` (set ``False`` to skip images entirely).

    In a ``DataLoader`` with workers, each worker reads every n-th file (use ``batch_size=None``: episodes
    differ in length). Iterating yields ``[T]`` TensorDicts with the keys of ``env.rollout`` (``rgb``, ``pose``,
    ``goal``, ``reward_weights``, ``action``, ``logits`` (= log π of all 6 actions),
    ``action_log_prob``, ``("next", "sub_rewards" | "task_reward" | "reward" | metrics | done flags |
    "rgb" | "pose")``) and the non-tensor ``episode_info`` (file, episode index, house, target,
    policy/checkpoint metadata, summary).
    """

    def __init__(
        self,
        paths: str | Path | Iterable[str | Path],
        *,
        task: str | None = None,
        num_objectives: int | None = None,
        objectives: list[str] | None = None,
        decode_images: bool = True,
    ):
        super().__init__()
        self.files = _expand(paths)
        self.task, self.decode_images = task, decode_images
        self.objectives = list(objectives) if objectives is not None else None
        self.num_objectives = len(self.objectives) if self.objectives is not None else num_objectives
        if objectives is not None and num_objectives is not None and len(objectives) != num_objectives:
            raise ValueError(f"objectives {objectives} do not have num_objectives={num_objectives} entries")

    # ------------------------------------------------------------------ checks
    def _check(self, info: DatasetInfo) -> None:
        want = {"task": self.task, "K": self.num_objectives, "objectives": self.objectives}
        got = {"task": info.task, "K": info.num_objectives, "objectives": info.objectives}
        for key in ("task", "K", "objectives"):
            if want[key] is not None and want[key] != got[key]:
                raise DatasetMismatchError(
                    f"{info.path} records {key} = {got[key]!r} (task {info.task}, "
                    f"objectives {info.objectives}) but {key} = {want[key]!r} was requested"
                )
        if self.task is None:  # the first file decides for the rest
            self.task, self.num_objectives, self.objectives = info.task, info.num_objectives, info.objectives

    @staticmethod
    def _warn_truncated(records: _Records, complete: int, partial: str) -> None:
        if records.truncated_at is not None:
            warnings.warn(
                f"{records.path} is truncated or damaged after byte {records.truncated_at} of {records.size} "
                f"({records.error}); read {complete} complete episode(s){partial}",
                TruncatedFileWarning,
                stacklevel=3,
            )

    # ------------------------------------------------------------------ full episodes
    def _my_files(self) -> list[tuple[int, Path]]:
        """(index, path) of the files this process reads: all, or every n-th in a DataLoader worker."""
        from torch.utils.data import get_worker_info

        worker = get_worker_info()
        files = list(enumerate(self.files))
        return files if worker is None else files[worker.id :: worker.num_workers]

    def __iter__(self) -> Iterator[TensorDict]:
        for file_index, path in self._my_files():
            yield from self._episodes_of(file_index, path)

    def _episodes_of(self, file_index: int, path: Path, only: int | None = None) -> Iterator[TensorDict]:
        """The complete episodes of one file in file order (``only``: just the episode of that index,
        the others' messages are skipped without decoding)."""
        records = _Records(path, decode_chunks=True)
        info, current, complete, skipping = None, None, 0, False
        for kind, value in records:
            if kind == "info":
                info = value
                self._check(info)
            elif kind == "message":
                topic, data = value
                if topic == L.EPISODE_START_TOPIC:
                    if info is None:
                        raise DatasetFormatError(f"{path}: an episode before the '{L.DATASET_RECORD}' record")
                    with _malformed(f"{path}: an episode start message"):
                        start = json.loads(data)
                    if not isinstance(start, dict):
                        raise DatasetFormatError(f"{path}: an episode start message is not a JSON object")
                    skipping = only is not None and start.get("episode") != only
                    current = None if skipping else _EpisodeBuilder(start, info, self.decode_images)
                elif topic == L.EPISODE_END_TOPIC:
                    if skipping:
                        skipping, complete = False, complete + 1
                        continue
                    if current is None:
                        raise DatasetFormatError(f"{path}: an episode end without its start; the file is damaged")
                    with _malformed(f"{path}: episode {current.start.get('episode')!r}"):
                        episode = current.build(json.loads(data), file_index)
                    current, complete = None, complete + 1
                    yield episode
                    if only is not None:
                        return
                elif current is not None:
                    with _malformed(f"{path}: a {topic} message of episode {current.start.get('episode')!r}"):
                        current.add(topic, data)
        if info is None and records.truncated_at is None:
            raise DatasetFormatError(
                f"{path} is an MCAP file but not a pbrl episode dataset (no '{L.DATASET_RECORD}' metadata record)"
            )
        partial = (
            (f"; dropped the incomplete episode {current.start.get('episode')} ({current.steps} step(s) recorded)")
            if current is not None
            else ""
        )
        self._warn_truncated(records, complete, partial)

    # ------------------------------------------------------------------ one episode
    def episode(self, episode: int, file_index: int = 0) -> TensorDict:
        """The episode of index ``episode`` in file ``file_index``, as one item of iteration would give it.

        A complete file is read through its indexes: only the chunks of that episode (found by its
        summary record's time range) are decompressed. A cut-off file is streamed up to the episode.
        ``KeyError`` if the file holds no complete episode of that index."""
        path = self.files[file_index]
        found = _indexed_episode(self, path, int(episode), file_index)
        if found is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", TruncatedFileWarning)  # DatasetEpisodes.read warned already
                found = next(self._episodes_of(file_index, path, only=int(episode)), None)
        if found is None:
            raise KeyError(f"{path} holds no complete episode {episode}")
        return found

    # ------------------------------------------------------------------ summaries only
    def summaries(self, with_info: bool = False) -> Iterator[TensorDict]:
        """Per-episode ``[]`` TensorDicts: summed ``sub_rewards`` [K] (float64), ``reward_weights``,
        ``task_return``, ``return``, ``length``, ``terminated``/``truncated``, ``metrics``,
        ``episode`` and ``file_index``; with ``with_info`` also the non-tensor ``episode_info``.
        Reads only the summary records between chunks: no decompression, no image decoding."""
        for file_index, path in self._my_files():
            records = _Records(path, decode_chunks=False)
            names, complete = None, 0
            for kind, value in records:
                if kind == "info":
                    self._check(value)
                    names = value.objectives
                elif kind == "episode":
                    if names is None:
                        raise DatasetFormatError(f"{path}: episode record before the '{L.DATASET_RECORD}' record")
                    with _malformed(f"{path}: an '{L.EPISODE_RECORD}' record"):
                        td = _summary_td(value["summary"], names, file_index)
                        if with_info:
                            s = value["summary"]
                            td.set_non_tensor(
                                "episode_info",
                                {
                                    "file": str(path),
                                    "episode": s["episode"],
                                    "task": s["task"],
                                    "target": s.get("target"),
                                    "house": s.get("house"),
                                    "metadata": value["metadata"],
                                },
                            )
                    complete += 1
                    yield td
            if names is None and records.truncated_at is None:
                raise DatasetFormatError(
                    f"{path} is an MCAP file but not a pbrl episode dataset (no '{L.DATASET_RECORD}' metadata record)"
                )
            self._warn_truncated(records, complete, "")

    def summary_table(self) -> TensorDict:
        """All episodes' summaries stacked into one ``[N]`` TensorDict (``sub_rewards`` is ``[N, K]``)."""
        rows = list(self.summaries())
        if not rows:
            raise ValueError(f"no complete episodes in {[str(f) for f in self.files]}")
        return torch.stack(rows)


def _expand(paths) -> list[Path]:
    items = [paths] if isinstance(paths, (str, Path)) else list(paths)
    files: list[Path] = []
    for p in map(Path, items):
        if p.is_dir():
            found = sorted(p.glob("*.mcap"))
            if not found:
                raise FileNotFoundError(f"{p}: directory holds no *.mcap files")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise FileNotFoundError(f"{p}: no such file or directory")
    if not files:
        raise ValueError("no dataset files given")
    return files
