"""The file opens with the standard MCAP tooling: Foxglove schema names, protobuf and JSON decoding, indexes."""

import io
import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from PIL import Image

from pbrl.data import EpisodeRecorder

FOXGLOVE = {"/camera/rgb": "foxglove.CompressedImage", "/agent/pose": "foxglove.PoseInFrame",
            "/tf": "foxglove.FrameTransform", "/map": "foxglove.Grid"}
JSON_TOPICS = ["/episode/start", "/reward_weights", "/action", "/policy/log_probs", "/sub_rewards", "/task_reward",
               "/episode/end"]
TYPES = {"object": dict, "number": (int, float), "integer": int, "string": str, "boolean": bool, "null": type(None)}


def conforms(schema: dict, value) -> bool:
    """The JSON-schema keywords these channels use: type (or list of types), properties, required, enum, bounds."""
    types = schema.get("type")
    if types is not None:
        types = [types] if isinstance(types, str) else types
        if not any(isinstance(value, TYPES[t]) and not (t in ("number", "integer") and isinstance(value, bool))
                   for t in types):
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
    with EpisodeRecorder(path, task="objectnav", objectives=["time_efficiency", "path_efficiency", "house_exploration",
                                                             "object_exploration", "safety"],
                         target_categories=categories, image_format="png", compression=compression) as rec:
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
    assert len(decoded["/camera/rgb"]) == len(decoded["/agent/pose"]) == t + 1 and len(decoded["/tf"]) == 2 * (t + 1)
    first = decoded["/camera/rgb"][0][1]
    assert first.format == "png" and np.array_equal(np.asarray(Image.open(io.BytesIO(first.data))), td["rgb"][0].numpy())
    pose = decoded["/agent/pose"][1][1]
    assert pose.frame_id == "world" and pose.pose.position.x == pytest.approx(float(td["pose"][1, 0]))
    assert 2 * math.atan2(pose.pose.orientation.z, pose.pose.orientation.w) == pytest.approx(float(td["pose"][1, 2]), abs=1e-6)
    frames = {(m.parent_frame_id, m.child_frame_id) for _, m in decoded["/tf"]}
    assert frames == {("world", "base_link"), ("base_link", "camera")}
    (_, grid), = decoded["/map"]
    assert grid.column_count == house.grid.shape[1] and grid.cell_size.x == pytest.approx(house.grid.resolution)
    cells = np.frombuffer(grid.data, np.uint8).reshape(*house.grid.shape, 2)
    assert np.array_equal(cells[..., 0].astype(bool), house.grid.reachable)
    assert [f.name for f in grid.fields] == ["reachable", "occupied"]
    times = [lt for lt, _ in decoded["/agent/pose"]]
    assert times == sorted(times) and len(set(times)) == t + 1  # one time per step, in order
    assert [len(jsons[k]) for k in ("/action", "/sub_rewards", "/task_reward", "/policy/log_probs")] == [t] * 4
    assert jsons["/episode/start"][0]["house"]["seed"] == house.seed
    assert set(jsons["/policy/log_probs"][0]["log_probs"]) == {"MoveAhead", "RotateRight", "RotateLeft", "Done",
                                                               "LookUp", "LookDown"}
    assert names == ["pbrl.dataset", "pbrl.episode"]
