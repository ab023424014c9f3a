"""The layout of a pbrl episode dataset in MCAP: topics, frames, record names and JSON schemas.

One file holds many episodes, written one after another (docs/mcap_format.md has the full
description). The writer (:mod:`pbrl.data.mcap_writer`) and the reader (:mod:`pbrl.data.mcap_reader`)
both take their names from here, so the format is defined in one place.

File:      Header · Metadata ``pbrl.dataset`` (format, version, task, K, objective and action names)
Episode e: ``/episode/start`` · ``/reward_weights`` · ``/map`` (foxglove.Grid) at the first step's time,
           then per step t: ``/camera/rgb`` (foxglove.CompressedImage) · ``/camera/calibration``
           (foxglove.CameraCalibration) · ``/agent/pose`` (foxglove.PoseInFrame) · ``/tf``
           (foxglove.FrameTransform world→base_link, base_link→camera, camera→camera_optical)
           · ``/action`` · ``/policy/log_probs`` · ``/sub_rewards`` · ``/task_reward``;
           at t = T the last observation (image, pose, tf) and ``/episode/end``;
           then the chunk is closed and a Metadata ``pbrl.episode`` record (the episode's summary)
           follows it, so a summary on disk means every message of its episode is on disk too.
"""

from __future__ import annotations

from pbrl.envs.tasks.navigation import ACTIONS

FORMAT = "pbrl-episodes"
FORMAT_VERSION = 1
DATASET_RECORD = "pbrl.dataset"  # file-level Metadata record
EPISODE_RECORD = "pbrl.episode"  # per-episode Metadata record (the summary), written after its chunk

#: ``camera`` is the camera body (x forward, y left, z up, pitched down by the horizon);
#: ``camera_optical`` is the image's frame as Foxglove projects it (z forward, x right, y down).
WORLD_FRAME, BASE_FRAME, CAMERA_FRAME, CAMERA_OPTICAL_FRAME = "world", "base_link", "camera", "camera_optical"
#: camera → camera_optical: the fixed rotation (x, y, z, w) taking x-forward/z-up axes to z-forward/y-down
OPTICAL_ROTATION = (-0.5, 0.5, -0.5, 0.5)

IMAGE_TOPIC = "/camera/rgb"
CALIBRATION_TOPIC = "/camera/calibration"
POSE_TOPIC = "/agent/pose"
TF_TOPIC = "/tf"
MAP_TOPIC = "/map"
EPISODE_START_TOPIC = "/episode/start"
EPISODE_END_TOPIC = "/episode/end"
REWARD_WEIGHTS_TOPIC = "/reward_weights"
ACTION_TOPIC = "/action"
LOG_PROBS_TOPIC = "/policy/log_probs"
SUB_REWARDS_TOPIC = "/sub_rewards"
TASK_REWARD_TOPIC = "/task_reward"

#: Foxglove well-known schema of each protobuf topic.
PROTOBUF_TOPICS = {
    IMAGE_TOPIC: "foxglove.CompressedImage",
    CALIBRATION_TOPIC: "foxglove.CameraCalibration",
    POSE_TOPIC: "foxglove.PoseInFrame",
    TF_TOPIC: "foxglove.FrameTransform",
    MAP_TOPIC: "foxglove.Grid",
}

_INDEX = {
    "episode": {"type": "integer", "description": "episode index in this file"},
    "step": {"type": "integer", "description": "time step t within the episode"},
}


def _named(names, description: str) -> dict:
    return {
        "type": "object",
        "description": description,
        "properties": {n: {"type": "number"} for n in names},
        "required": list(names),
    }


def _object(title: str, properties: dict, required: list[str]) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
    }


def json_schemas(objectives: list[str]) -> dict[str, dict]:
    """topic -> JSON schema of its messages (the objective names are the sub-reward fields)."""
    step = ["episode", "step"]
    nullable = {"type": ["number", "null"]}
    return {
        EPISODE_START_TOPIC: _object(
            "pbrl.EpisodeStart",
            {
                "episode": _INDEX["episode"],
                "task": {"type": "string"},
                "reward_weights": _named(objectives, "w on the simplex, one entry per objective"),
                "goal": {"type": ["integer", "null"], "description": "goal category index (ObjectNav)"},
                "target": {"type": ["string", "null"], "description": "goal category name (ObjectNav)"},
                "house": {"type": ["object", "null"], "description": "preset, seed, split of the house"},
                "metadata": {"type": "object", "description": "policy, checkpoint, seed, config, ..."},
            },
            ["episode", "task", "reward_weights"],
        ),
        REWARD_WEIGHTS_TOPIC: _object(
            "pbrl.RewardWeights",
            {**_INDEX, "reward_weights": _named(objectives, "w from this step on")},
            [*step, "reward_weights"],
        ),
        ACTION_TOPIC: _object(
            "pbrl.Action",
            {
                **_INDEX,
                "action": {"type": "integer", "minimum": 0, "maximum": len(ACTIONS) - 1},
                "name": {"type": "string", "enum": list(ACTIONS)},
            },
            [*step, "action", "name"],
        ),
        LOG_PROBS_TOPIC: _object(
            "pbrl.ActionLogProbs",
            {
                **_INDEX,
                "log_probs": {
                    "type": "object",
                    "description": "log π(a|s) of every action (null = -inf)",
                    "properties": {a: nullable for a in ACTIONS},
                },
                "action_log_prob": nullable,
            },
            [*step, "log_probs", "action_log_prob"],
        ),
        SUB_REWARDS_TOPIC: _object(
            "pbrl.SubRewards",
            {**_INDEX, "sub_rewards": _named(objectives, "r_k(s_t, a_t) of the transition t → t+1")},
            [*step, "sub_rewards"],
        ),
        TASK_REWARD_TOPIC: _object(
            "pbrl.TaskReward",
            {
                **_INDEX,
                "task_reward": {"type": "number", "description": "unweighted task reward"},
                "reward": {"type": ["number", "null"], "description": "scalarised reward w·r + task reward"},
            },
            [*step, "task_reward", "reward"],
        ),
        EPISODE_END_TOPIC: _object(
            "pbrl.EpisodeEnd",
            {
                "episode": _INDEX["episode"],
                "length": {"type": "integer"},
                "terminated": {"type": "boolean"},
                "truncated": {"type": "boolean"},
                "sub_rewards": _named(objectives, "per-episode sums of the sub-rewards"),
                "task_return": {"type": "number"},
                "return": {"type": ["number", "null"]},
                "metrics": {"type": "object", "description": "the task's episode metrics (success, SPL, ...)"},
            },
            ["episode", "length", "sub_rewards", "task_return", "return", "metrics"],
        ),
    }
