"""The file opens with the standard MCAP tooling: Foxglove schema names, protobuf and JSON decoding, indexes."""

import io
import json
import math

import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from PIL import Image

from pbrl.data import EpisodeRecorder

FOXGLOVE = {
    "/camera/rgb": "foxglove.CompressedImage",
    "/camera/calibration": "foxglove.CameraCalibration",
    "/agent/pose": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransform",
    "/map": "foxglove.Grid",
}
JSON_TOPICS = [
    "/episode/start",
    "/reward_weights",
    "/action",
    "/policy/log_probs",
    "/sub_rewards",
    "/task_reward",
    "/episode/end",
]
TYPES = {"object": dict, "number": (int, float), "integer": int, "string": str, "boolean": bool, "null": type(None)}


def conforms(schema: dict, value) -> bool:
    """The JSON-schema keywords these channels use: type (or list of types), properties, required, enum, bounds."""
    types = schema.get("type")
    if types is not None:
        types = [types] if isinstance(types, str) else types
        if not any(
            isinstance(value, TYPES[t]) and not (t in ("number", "integer") and isinstance(value, bool)) for t in types
        ):
            return False
    if "enum" in schema and value not in schema["enum"]:
        return False
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if value < schema.get("minimum", -math.inf) or value > schema.get("maximum", math.inf):
            return False
    if isinstance(value, dict):
        if any(k not in value for k in schema.get("required", [])):
            return False
        return all(conforms(schema["properties"][k], v) for k, v in value.items() if k in schema.get("properties", {}))
    return True


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_standard_decoders_read_every_message(tmp_path, rollouts, compression):
    td, house, categories = rollouts[0]
    path = tmp_path / "fox.mcap"
    with EpisodeRecorder(
        path,
        task="objectnav",
        objectives=["time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety"],
        target_categories=categories,
        image_format="png",
        compression=compression,
    ) as rec:
        rec.write_episode(td, house=house)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {compression}
        assert all(c.message_index_offsets for c in summary.chunk_indexes)  # indexed
        schema_of = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        for topic, name in FOXGLOVE.items():
            assert schema_of[topic].name == name and schema_of[topic].encoding == "protobuf"
        for topic in JSON_TOPICS:
            assert schema_of[topic].encoding == "jsonschema"
        decoded = {}
        for _, channel, message, proto in reader.iter_decoded_messages(topics=list(FOXGLOVE)):
            decoded.setdefault(channel.topic, []).append((message.log_time, proto))
        jsons = {}
        for _, channel, message in reader.iter_messages(topics=JSON_TOPICS):
            value = json.loads(message.data)
            assert conforms(json.loads(schema_of[channel.topic].data), value), (channel.topic, value)
            jsons.setdefault(channel.topic, []).append(value)
        names = [m.name for m in reader.iter_metadata()]
    t = len(td)
    assert len(decoded["/camera/rgb"]) == len(decoded["/camera/calibration"]) == len(decoded["/agent/pose"]) == t + 1
    assert len(decoded["/tf"]) == 3 * (t + 1)
    first = decoded["/camera/rgb"][0][1]
    assert first.format == "png" and np.array_equal(
        np.asarray(Image.open(io.BytesIO(first.data))), td["rgb"][0].numpy()
    )
    pose = decoded["/agent/pose"][1][1]
    assert pose.frame_id == "world" and pose.pose.position.x == pytest.approx(float(td["pose"][1, 0]))
    assert 2 * math.atan2(pose.pose.orientation.z, pose.pose.orientation.w) == pytest.approx(
        float(td["pose"][1, 2]), abs=1e-6
    )
    frames = {(m.parent_frame_id, m.child_frame_id) for _, m in decoded["/tf"]}
    assert frames == {("world", "base_link"), ("base_link", "camera"), ("camera", "camera_optical")}
    assert {m.frame_id for _, m in decoded["/camera/rgb"] + decoded["/camera/calibration"]} == {"camera_optical"}
    ((_, grid),) = decoded["/map"]
    assert grid.column_count == house.grid.shape[1] and grid.cell_size.x == pytest.approx(house.grid.resolution)
    cells = np.frombuffer(grid.data, np.uint8).reshape(*house.grid.shape, 2)
    assert np.array_equal(cells[..., 0].astype(bool), house.grid.reachable)
    assert [f.name for f in grid.fields] == ["reachable", "occupied"]
    times = [lt for lt, _ in decoded["/agent/pose"]]
    assert times == sorted(times) and len(set(times)) == t + 1  # one time per step, in order
    assert [len(jsons[k]) for k in ("/action", "/sub_rewards", "/task_reward", "/policy/log_probs")] == [t] * 4
    assert jsons["/episode/start"][0]["house"]["seed"] == house.seed
    assert set(jsons["/policy/log_probs"][0]["log_probs"]) == {
        "MoveAhead",
        "RotateRight",
        "RotateLeft",
        "Done",
        "LookUp",
        "LookDown",
    }
    assert names == ["pbrl.dataset", "pbrl.episode"]


def _rotate(q, v):
    """v rotated by the unit quaternion q (foxglove.Quaternion)."""
    u = np.array([q.x, q.y, q.z])
    v = np.asarray(v, float)
    return v + 2 * q.w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


def _to_child(tf, p):
    """A point in tf's parent frame, expressed in its child frame (FrameTransform: the child's pose in the parent)."""
    inv = type(tf.rotation)(x=-tf.rotation.x, y=-tf.rotation.y, z=-tf.rotation.z, w=tf.rotation.w)
    return _rotate(inv, np.asarray(p, float) - [tf.translation.x, tf.translation.y, tf.translation.z])


@pytest.mark.parametrize("heading, horizon", [(0.0, 0.0), (2.1, 30.0), (-1.0, -30.0)])
def test_the_3d_panel_can_project_the_image(tmp_path, heading, horizon):
    """Decoded with the standard decoders, /tf takes a world point through base_link → camera →
    camera_optical, and /camera/calibration's pinhole projects it where the agent camera sees it: a point
    straight ahead of the lens on the image centre, one at half the FOV above it on the top edge."""
    from tests.data.episodes import synthetic_episode

    td = synthetic_episode(2, resolution=32)
    td["pose"][:] = torch.tensor([1.5, 2.5, heading, horizon])
    path = tmp_path / "proj.mcap"
    with EpisodeRecorder(
        path, task="objectnav", objectives=["a", "b", "c", "d", "e"], camera_height=0.87, camera_fov_degrees=63.453
    ) as rec:
        rec.write_episode(td)
    with open(path, "rb") as f:
        msgs = [
            (c.topic, m.log_time, p)
            for _, c, m, p in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/tf", "/camera/calibration"]
            )
        ]
    t0 = min(t for _, t, _ in msgs)
    tfs = {p.child_frame_id: p for topic, t, p in msgs if topic == "/tf" and t == t0}
    (cal,) = [p for topic, t, p in msgs if topic == "/camera/calibration" and t == t0]
    assert (cal.width, cal.height) == (32, 32) and cal.frame_id == "camera_optical"
    K = np.array(cal.K).reshape(3, 3)

    def pixel(world):
        p = world
        for child in ("base_link", "camera", "camera_optical"):
            p = _to_child(tfs[child], p)
        assert p[2] > 0, "in front of the camera: z forward in the optical frame"
        uvw = K @ p
        return uvw[:2] / uvw[2]

    lens = np.array([1.5, 2.5, 0.87])
    pitch, half = math.radians(horizon), math.radians(63.453) / 2

    def ahead(up):  # a point 2 m from the lens, `up` radians above the optical axis
        a = -pitch + up
        return lens + 2 * np.array([math.cos(heading) * math.cos(a), math.sin(heading) * math.cos(a), math.sin(a)])

    np.testing.assert_allclose(pixel(ahead(0.0)), [15.5, 15.5], atol=1e-4)  # float32 poses
    np.testing.assert_allclose(pixel(ahead(half)), [15.5, -0.5], atol=1e-4)  # the top edge of row 0
    left = lens + 2 * np.array([math.cos(heading + 0.3), math.sin(heading + 0.3), 0.0]) if horizon == 0 else None
    if left is not None:
        assert pixel(left)[0] < 15.5, "a point to the agent's left is on the image's left (x right)"
