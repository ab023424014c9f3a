"""Record episodes (TorchRL TensorDicts) to an MCAP file that Foxglove Studio opens usefully.

:class:`EpisodeRecorder` takes one episode at a time — the ``[T]`` (or ``[1, T]``) TensorDict that
``env.rollout`` returns, or steps handed over one by one — plus its metadata, and writes it in the
layout of :mod:`pbrl.data.mcap_layout`: images as ``foxglove.CompressedImage``, the agent pose as
``foxglove.PoseInFrame`` and ``foxglove.FrameTransform``, the house's navigation grid as
``foxglove.Grid``, and JSON-schema channels for actions, log-probabilities, sub-rewards, task
reward, reward weights and episode metadata. Files are chunked (zstd or lz4) and indexed; each
episode closes its chunk and is flushed to disk, so a writer killed mid-run leaves every finished
episode readable.
"""

from __future__ import annotations

import io
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector2_pb2 import Vector2
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema
from tensordict import TensorDictBase

import pbrl
from pbrl.data import mcap_layout as L

__all__ = ["EpisodeRecorder", "IMAGE_FORMATS"]

IMAGE_FORMATS = ("jpeg", "png")
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def encode_image(rgb: np.ndarray, image_format: str, jpeg_quality: int) -> bytes:
    """uint8 [H, W, 3] -> JPEG or PNG bytes."""
    from PIL import Image

    buf = io.BytesIO()
    if image_format == "jpeg":
        Image.fromarray(rgb).save(buf, format="JPEG", quality=jpeg_quality)
    else:
        Image.fromarray(rgb).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _json_number(x: float) -> float | None:
    """JSON has no infinities: log π = -inf (an impossible action) is written as null."""
    return None if math.isinf(x) else x


class EpisodeRecorder:
    """Write episodes of one task (K objectives) to ``path``.

    Args:
        task: ``"objectnav"`` or ``"fleenav"`` (recorded; the reader checks it).
        objectives: the K objective names, in the order of ``sub_rewards`` / ``reward_weights``.
        target_categories: goal index -> category name (ObjectNav), for the episode metadata.
        image_format: ``"jpeg"`` (small, lossy) or ``"png"`` (lossless).
        compression: chunk compression ``"zstd"``, ``"lz4"`` or ``"none"``.
        chunk_size: bytes after which a chunk is closed (each episode closes its last chunk too).
        step_seconds: time between steps on the file's timeline (Foxglove plays it back at this rate).
        start_time_ns: log time of the first message; default: now.
        camera_height: height of the camera frame above base_link (m).
        camera_fov_degrees: the camera's field of view (square images: the same both ways), for the
            ``/camera/calibration`` pinhole model Foxglove projects the images with.
        dataset_info: extra string fields for the file-level ``pbrl.dataset`` record.

    Use as a context manager, or call :meth:`close`; a file that is never closed still reads back up
    to its last finished episode.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        task: str,
        objectives: list[str] | tuple[str, ...],
        target_categories: list[str] | None = None,
        image_format: str = "jpeg",
        jpeg_quality: int = 90,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        step_seconds: float = 0.1,
        start_time_ns: int | None = None,
        camera_height: float = 0.87,
        camera_fov_degrees: float = 63.453,
        dataset_info: dict[str, str] | None = None,
    ):
        if image_format not in IMAGE_FORMATS:
            raise ValueError(f"image_format must be one of {IMAGE_FORMATS}, got {image_format!r}")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}")
        if not objectives:
            raise ValueError("objectives must name the K objectives (got none)")
        if not 1 <= int(jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.task, self.objectives = task, list(objectives)
        self.target_categories = list(target_categories) if target_categories is not None else None
        self.image_format, self.jpeg_quality = image_format, int(jpeg_quality)
        self.step_ns = int(round(step_seconds * 1e9))
        self.camera_height = float(camera_height)
        self.camera_fov_degrees = float(camera_fov_degrees)
        self._clock = int(time.time_ns() if start_time_ns is None else start_time_ns)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression])
        self._writer.start(profile="", library=f"pbrl {pbrl.__version__}")
        self._writer.add_metadata(
            L.DATASET_RECORD,
            {
                "format": L.FORMAT,
                "format_version": str(L.FORMAT_VERSION),
                "task": task,
                "num_objectives": str(len(self.objectives)),
                "objectives": json.dumps(self.objectives),
                "actions": json.dumps(list(L.ACTIONS)),
                "image_format": image_format,
                "step_seconds": repr(float(step_seconds)),
                **{k: str(v) for k, v in (dataset_info or {}).items()},
            },
        )
        self._channels: dict[str, int] = {}
        schemas = L.json_schemas(self.objectives)
        for topic, schema in schemas.items():
            sid = self._writer.register_schema(
                name=schema["title"], encoding=SchemaEncoding.JSONSchema, data=json.dumps(schema).encode()
            )
            self._channels[topic] = self._writer.register_channel(topic, MessageEncoding.JSON, sid)
        proto = {
            "foxglove.CompressedImage": CompressedImage,
            "foxglove.CameraCalibration": CameraCalibration,
            "foxglove.PoseInFrame": PoseInFrame,
            "foxglove.FrameTransform": FrameTransform,
            "foxglove.Grid": Grid,
        }
        for topic, name in L.PROTOBUF_TOPICS.items():
            sid = register_schema(self._writer, proto[name])
            self._channels[topic] = self._writer.register_channel(topic, MessageEncoding.Protobuf, sid)
        self.num_episodes = 0
        self._steps: list[TensorDictBase] = []
        self._pending: dict | None = None
        self._closed = False

    # ------------------------------------------------------------------ public API
    def write_episode(self, episode: TensorDictBase, *, house=None, metadata: dict | None = None) -> int:
        """Write one finished episode; returns its index in the file.

        ``episode``: ``[T]`` or ``[1, T]`` TensorDict with ``rgb``, ``pose``, ``reward_weights``,
        ``action`` and (optional) ``logits`` / ``action_log_prob``, ``goal``, and under ``next``:
        ``sub_rewards``, ``task_reward``, ``reward``, ``terminated``/``truncated``, the task's
        metrics, ``rgb`` and ``pose`` (the last observation). ``house``: the episode's
        :class:`~pbrl.envs.houses.house.House` (its grid becomes ``/map``; preset and seed go to
        the metadata; without one, ``metadata["house"]`` may carry that dict). ``metadata``:
        JSON-able extras (policy, checkpoint, seed, config, ...).
        """
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        ep = _as_episode(episode)
        fields = self._episode_fields(ep)
        return self._write(fields, house, dict(metadata or {}))

    def begin_episode(self, *, house=None, metadata: dict | None = None) -> None:
        """Start an episode whose steps come one at a time through :meth:`add_step`."""
        if self._pending is not None:
            raise RuntimeError("begin_episode called twice without end_episode")
        self._pending, self._steps = {"house": house, "metadata": dict(metadata or {})}, []

    def add_step(self, step: TensorDictBase) -> None:
        """One step: a ``[]`` (or ``[1]``) TensorDict as ``env.step(policy(td))`` returns it."""
        if self._pending is None:
            raise RuntimeError("add_step before begin_episode")
        if step.batch_size.numel() != 1:
            raise ValueError(f"add_step takes one env's step ([] or [1]), got batch size {list(step.batch_size)}")
        self._steps.append(step.reshape(-1)[0] if step.batch_dims else step)

    def end_episode(self) -> int:
        """Write the steps given since :meth:`begin_episode` as one episode; returns its index."""
        if self._pending is None or not self._steps:
            raise RuntimeError("end_episode without begin_episode and at least one add_step")
        pending, steps = self._pending, self._steps
        self._pending, self._steps = None, []
        return self.write_episode(torch.stack(steps), house=pending["house"], metadata=pending["metadata"])

    def close(self) -> None:
        """Write the summary section (indexes, statistics) and close the file."""
        if not self._closed:
            self._writer.finish()
            self._file.close()
            self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ conversion
    def _episode_fields(self, ep: TensorDictBase) -> dict:
        """The per-step arrays of an episode as numpy / Python values (one conversion per key)."""
        k = len(self.objectives)
        nxt = ep.get("next")
        sub = nxt.get("sub_rewards").reshape(len(ep), -1)
        if sub.shape[-1] != k:
            raise ValueError(
                f"episode has {sub.shape[-1]} sub-rewards per step but this file records K={k} "
                f"objectives {self.objectives}"
            )
        weights = ep.get("reward_weights").reshape(len(ep), -1)
        if weights.shape[-1] != k:
            raise ValueError(f"episode has reward_weights of size {weights.shape[-1]}, expected K={k}")
        action = ep.get("action")
        if action.ndim > 1 and action.shape[-1] == len(L.ACTIONS):  # one-hot
            action = action.argmax(-1)
        action = action.reshape(len(ep)).long()
        if "logits" in ep.keys():
            log_probs = torch.log_softmax(ep.get("logits").float().reshape(len(ep), -1), -1)
            chosen = log_probs.gather(1, action[:, None])[:, 0]
        else:
            log_probs = None
            chosen = ep.get("action_log_prob").reshape(len(ep)) if "action_log_prob" in ep.keys() else None
        terminated = (
            nxt.get("terminated").reshape(-1)[-1] if "terminated" in nxt.keys() else nxt.get("done").reshape(-1)[-1]
        )
        truncated = nxt.get("truncated").reshape(-1)[-1] if "truncated" in nxt.keys() else torch.tensor(False)
        metrics = {key: float(nxt.get(key).reshape(-1)[-1]) for key in _metric_keys(nxt)}
        frames = None
        if "rgb" in ep.keys():
            frames = torch.cat([ep.get("rgb"), nxt.get("rgb")[-1:]]) if "rgb" in nxt.keys() else ep.get("rgb")
            frames = frames.cpu().numpy()
        poses = ep.get("pose").reshape(len(ep), 4)
        poses = torch.cat([poses, nxt.get("pose").reshape(len(ep), 4)[-1:]]) if "pose" in nxt.keys() else poses
        goal = int(ep.get("goal").reshape(-1)[0]) if "goal" in ep.keys() else None
        task_reward = nxt.get("task_reward").reshape(len(ep)).double()
        reward = nxt.get("reward").reshape(len(ep)) if "reward" in nxt.keys() else None
        return {
            "frames": frames,
            "poses": poses.double().cpu().numpy(),
            "action": action.tolist(),
            "log_probs": None if log_probs is None else log_probs.tolist(),
            "action_log_prob": None if chosen is None else chosen.tolist(),
            "sub_rewards": sub.tolist(),
            "weights": weights.tolist(),
            "task_reward": task_reward.tolist(),
            "reward": None if reward is None else reward.tolist(),
            "goal": goal,
            "sub_reward_sums": sub.double().sum(0).tolist(),
            "task_return": float(task_reward.sum()),
            "return": float(reward.double().sum()) if reward is not None else None,
            "terminated": bool(terminated),
            "truncated": bool(truncated),
            "metrics": metrics,
        }

    # ------------------------------------------------------------------ writing
    def _json(self, topic: str, t: int, payload: dict) -> None:
        self._writer.add_message(self._channels[topic], t, json.dumps(payload).encode(), t)

    def _proto(self, topic: str, t: int, message) -> None:
        self._writer.add_message(self._channels[topic], t, message.SerializeToString(), t)

    def _write(self, f: dict, house, metadata: dict) -> int:
        e, names, t0 = self.num_episodes, self.objectives, self._clock
        steps = len(f["action"])
        named = lambda v: dict(zip(names, v))  # noqa: E731
        target = self.target_categories[f["goal"]] if f["goal"] is not None and self.target_categories else None
        house_info = (
            {"preset": house.preset, "seed": int(house.seed), "width": house.width, "depth": house.depth}
            if house is not None
            else metadata.pop("house", None)
        )
        start = {
            "episode": e,
            "task": self.task,
            "reward_weights": named(f["weights"][0]),
            "goal": f["goal"],
            "target": target,
            "house": house_info,
            "metadata": metadata,
        }
        self._json(L.EPISODE_START_TOPIC, t0, start)
        if house is not None:
            self._proto(L.MAP_TOPIC, t0, _grid_message(house, t0))
        last_w = None
        for t in range(steps + 1):
            ts = t0 + t * self.step_ns
            frame = f["frames"][t] if f["frames"] is not None and t < len(f["frames"]) else None
            if t < len(f["poses"]):
                self._write_observation(ts, frame, f["poses"][t])
            if t == steps:
                break
            if f["weights"][t] != last_w:
                last_w = f["weights"][t]
                self._json(L.REWARD_WEIGHTS_TOPIC, ts, {"episode": e, "step": t, "reward_weights": named(last_w)})
            a = f["action"][t]
            self._json(L.ACTION_TOPIC, ts, {"episode": e, "step": t, "action": a, "name": L.ACTIONS[a]})
            if f["action_log_prob"] is not None:
                lp = (
                    None
                    if f["log_probs"] is None
                    else {n: _json_number(v) for n, v in zip(L.ACTIONS, f["log_probs"][t])}
                )
                self._json(
                    L.LOG_PROBS_TOPIC,
                    ts,
                    {
                        "episode": e,
                        "step": t,
                        "log_probs": lp,
                        "action_log_prob": _json_number(f["action_log_prob"][t]),
                    },
                )
            self._json(L.SUB_REWARDS_TOPIC, ts, {"episode": e, "step": t, "sub_rewards": named(f["sub_rewards"][t])})
            self._json(
                L.TASK_REWARD_TOPIC,
                ts,
                {
                    "episode": e,
                    "step": t,
                    "task_reward": f["task_reward"][t],
                    "reward": None if f["reward"] is None else f["reward"][t],
                },
            )
        end = {
            "episode": e,
            "length": steps,
            "terminated": f["terminated"],
            "truncated": f["truncated"],
            "sub_rewards": named(f["sub_reward_sums"]),
            "task_return": f["task_return"],
            "return": f["return"],
            "metrics": f["metrics"],
        }
        t_end = t0 + steps * self.step_ns
        self._json(L.EPISODE_END_TOPIC, t_end, end)
        # close the chunk, then the summary record: a summary on disk implies its whole episode is
        self._writer.flush()
        summary = {
            **end,
            "reward_weights": start["reward_weights"],
            "goal": f["goal"],
            "target": target,
            "house": house_info,
            "task": self.task,
            "start_time_ns": t0,
            "end_time_ns": t_end,
        }
        self._writer.add_metadata(
            L.EPISODE_RECORD,
            {"episode": str(e), "summary": json.dumps(summary), "metadata": json.dumps(metadata, default=str)},
        )
        self._file.flush()
        self._clock = t_end + 2 * self.step_ns  # a gap on the timeline between episodes
        self.num_episodes += 1
        return e

    def _write_observation(self, ts: int, frame: np.ndarray | None, pose: np.ndarray) -> None:
        if frame is not None:
            img = CompressedImage(
                frame_id=L.CAMERA_OPTICAL_FRAME,
                format=self.image_format,
                data=encode_image(frame, self.image_format, self.jpeg_quality),
            )
            img.timestamp.FromNanoseconds(ts)
            self._proto(L.IMAGE_TOPIC, ts, img)
            self._proto(
                L.CALIBRATION_TOPIC, ts, camera_calibration(frame.shape[1], frame.shape[0], self.camera_fov_degrees, ts)
            )
        x, y, heading, horizon = (float(v) for v in pose)
        yaw = Quaternion(x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2))
        p = PoseInFrame(frame_id=L.WORLD_FRAME, pose=Pose(position=Vector3(x=x, y=y, z=0.0), orientation=yaw))
        p.timestamp.FromNanoseconds(ts)
        self._proto(L.POSE_TOPIC, ts, p)
        base = FrameTransform(
            parent_frame_id=L.WORLD_FRAME,
            child_frame_id=L.BASE_FRAME,
            translation=Vector3(x=x, y=y, z=0.0),
            rotation=yaw,
        )
        base.timestamp.FromNanoseconds(ts)
        self._proto(L.TF_TOPIC, ts, base)
        pitch = math.radians(horizon)  # degrees down = positive rotation about base_link's y axis
        cam = FrameTransform(
            parent_frame_id=L.BASE_FRAME,
            child_frame_id=L.CAMERA_FRAME,
            translation=Vector3(x=0.0, y=0.0, z=self.camera_height),
            rotation=Quaternion(x=0.0, y=math.sin(pitch / 2), z=0.0, w=math.cos(pitch / 2)),
        )
        cam.timestamp.FromNanoseconds(ts)
        self._proto(L.TF_TOPIC, ts, cam)
        qx, qy, qz, qw = L.OPTICAL_ROTATION
        optical = FrameTransform(
            parent_frame_id=L.CAMERA_FRAME,
            child_frame_id=L.CAMERA_OPTICAL_FRAME,
            translation=Vector3(x=0.0, y=0.0, z=0.0),
            rotation=Quaternion(x=qx, y=qy, z=qz, w=qw),
        )
        optical.timestamp.FromNanoseconds(ts)
        self._proto(L.TF_TOPIC, ts, optical)


def camera_calibration(width: int, height: int, fov_degrees: float, ts: int) -> CameraCalibration:
    """The agent camera as an ideal pinhole in the optical frame: f = (height / 2) / tan(fov / 2) (the
    vertical FOV, as SAPIEN's camera takes it) on both axes (square pixels), the principal point at the
    image centre in OpenCV's pixel-centre convention, no distortion."""
    f = (height / 2) / math.tan(math.radians(fov_degrees) / 2)
    cx, cy = (width - 1) / 2, (height - 1) / 2
    msg = CameraCalibration(
        frame_id=L.CAMERA_OPTICAL_FRAME,
        width=int(width),
        height=int(height),
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=[f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=[f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )
    msg.timestamp.FromNanoseconds(ts)
    return msg


def _grid_message(house, ts: int) -> Grid:
    """The house's navigation raster as a foxglove.Grid in the world frame: per cell ``reachable``
    (the agent's disk fits) and ``occupied`` (an obstacle covers it), one byte each."""
    g = house.grid
    h, w = g.shape
    cells = np.stack([g.reachable, g.occupancy], -1).astype(np.uint8)  # rows along +y, columns along +x
    msg = Grid(
        frame_id=L.WORLD_FRAME,
        column_count=w,
        cell_size=Vector2(x=g.resolution, y=g.resolution),
        row_stride=2 * w,
        cell_stride=2,
        data=cells.tobytes(),
        fields=[
            PackedElementField(name="reachable", offset=0, type=PackedElementField.UINT8),
            PackedElementField(name="occupied", offset=1, type=PackedElementField.UINT8),
        ],
    )
    msg.timestamp.FromNanoseconds(ts)
    msg.pose.orientation.w = 1.0
    return msg


def _metric_keys(nxt: TensorDictBase) -> list[str]:
    from pbrl.envs.tasks import ALL_EPISODE_METRICS

    return sorted(k for k in nxt.keys() if k in ALL_EPISODE_METRICS)


def _as_episode(td: TensorDictBase) -> TensorDictBase:
    """``[T]`` episode from a ``[T]`` or ``[1, T]`` rollout; more than one env is an error."""
    if not isinstance(td, TensorDictBase):
        raise TypeError(f"expected a TensorDict episode, got {type(td).__name__}")
    if td.batch_dims == 2 and td.batch_size[0] == 1:
        td = td[0]
    if td.batch_dims != 1 or len(td) == 0:
        raise ValueError(
            f"an episode is a [T] (or [1, T]) TensorDict, got batch size {list(td.batch_size)}; "
            "split batched rollouts with pbrl.data.episodes.split_episodes"
        )
    missing = [
        k
        for k in ("pose", "reward_weights", "action", ("next", "sub_rewards"), ("next", "task_reward"))
        if k not in td.keys(include_nested=True)
    ]
    if missing:
        raise ValueError(f"episode TensorDict lacks {missing}")
    return td
