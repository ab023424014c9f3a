"""Roll N episodes of a policy and write them to one MCAP file (the work of ``pbrl record``).

The policy is a checkpoint (``checkpoint=PATH``, through ``load_policy``), or, where none exists,
``policy=random`` (uniform over the 6 actions), ``policy=scripted`` (the greedy geodesic agent) or
``policy=untrained`` (a randomly initialised actor-critic). Episodes run through the evaluation
:class:`~pbrl.evaluation.rollout.EpisodeRunner` on fixed seeds (episode batch ``i`` is reset with
``seed + i``) under ``w`` fixed, from a list, or drawn from Dirichlet(1) per batch; each finished
episode goes straight to :class:`~pbrl.data.mcap_writer.EpisodeRecorder`.

Policies without a distribution of their own get their exact one recorded as ``logits``: uniform
for ``random``; for ``scripted`` the mixture ``(1 − p)·δ(greedy action) + p·U{MoveAhead,
RotateRight, RotateLeft}`` that :class:`~pbrl.envs.scripted.GreedyGeodesicAgent` samples from.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from pbrl.configs import to_plain
from pbrl.data.mcap_writer import EpisodeRecorder
from pbrl.envs.scripted import GreedyGeodesicAgent
from pbrl.envs.tasks.navigation import ACTIONS, MOVE_AHEAD, ROTATE_LEFT, ROTATE_RIGHT
from pbrl.evaluation.rollout import EpisodeResult, EpisodeRunner, RandomPolicy, ScriptedPolicy, navigation_env
from pbrl.modules.simplex import sample_dirichlet, validate_weights

__all__ = ["record_episodes", "check_record_config", "UniformLogits", "ScriptedLogits", "episode_weights"]

POLICIES = ("ours", "random", "scripted", "untrained")
WEIGHT_MODES = ("dirichlet", "fixed", "list")


class UniformLogits:
    """TorchRL's ``RandomPolicy`` (uniform actions) plus its distribution: ``logits`` = 0, log π = −log 6."""

    def __init__(self, action_spec):
        self.policy = RandomPolicy(action_spec)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td = self.policy(td)
        td.set("logits", torch.zeros(*td.batch_size, len(ACTIONS), device=td.device))
        return td.set("action_log_prob", torch.full(td.batch_size, -math.log(len(ACTIONS)), device=td.device))


class ScriptedLogits:
    """:class:`~pbrl.evaluation.rollout.ScriptedPolicy` plus the log-probabilities of its action mixture."""

    RANDOM_ACTIONS = (MOVE_AHEAD, ROTATE_RIGHT, ROTATE_LEFT)  # what GreedyGeodesicAgent draws with random_prob

    def __init__(self, env, random_prob: float):
        self.policy = ScriptedPolicy(env, random_prob)
        self.greedy = GreedyGeodesicAgent(navigation_env(env), random_prob=0.0)
        self.random_prob = float(random_prob)

    def reseed(self, seed: int) -> None:
        self.policy.reseed(seed)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        greedy = self.greedy.act().to(td.device).reshape(-1)  # reads the env's state only
        td = self.policy(td)
        p = self.random_prob
        probs = torch.zeros(greedy.shape[0], len(ACTIONS), device=td.device)
        probs[:, list(self.RANDOM_ACTIONS)] = p / len(self.RANDOM_ACTIONS)
        probs[torch.arange(len(greedy)), greedy] += 1.0 - p
        logits = probs.log()  # -inf for actions the agent never takes here
        action = td.get("action").reshape(-1)
        td.set("logits", logits.reshape(*td.batch_size, len(ACTIONS)))
        return td.set("action_log_prob", logits.gather(1, action[:, None]).reshape(td.batch_size))


def episode_weights(rw: dict, num_objectives: int | None, batches: int) -> list[list[float]]:
    """One ``w`` per episode batch: ``fixed`` (``weights``), ``list`` (rows cycled) or ``dirichlet`` (seeded draws).
    ``num_objectives=None`` only validates the configured rows (before the env is built)."""
    mode = rw.get("mode", "dirichlet")
    if mode not in WEIGHT_MODES:
        raise ValueError(f"reward_weights.mode must be one of {', '.join(WEIGHT_MODES)}, got {mode!r}")
    weights = rw.get("weights")
    if mode == "dirichlet":
        if weights is not None:
            raise ValueError("reward_weights.mode=dirichlet draws its own weights; set weights only with fixed or list")
        if num_objectives is None:
            return []
        return sample_dirichlet(num_objectives, batches, rng=rw.get("seed")).tolist()
    if weights is None:
        raise ValueError(f"reward_weights.mode={mode} needs reward_weights.weights")
    rows = [weights] if mode == "fixed" else list(weights)
    if mode == "list" and not rows:
        raise ValueError("reward_weights.mode=list needs at least one row of weights")
    rows = [validate_weights(r, num_objectives, name="reward_weights.weights").tolist() for r in rows]
    return [rows[i % len(rows)] for i in range(batches)]


def check_record_config(c: dict) -> None:
    """Every value of a record config (``pbrl/configs/record.yaml``'s keys), the key named; ``out`` must
    be writable. Reads and writes nothing but a probe file (removed at once)."""
    if c["policy"] not in POLICIES:
        raise ValueError(f"unknown policy {c['policy']!r}; choose one of {', '.join(POLICIES)}")
    if c["policy"] == "ours" and not c["checkpoint"]:
        raise ValueError("policy=ours needs checkpoint=PATH (or record policy=random|scripted|untrained without one)")
    if c["policy"] != "ours" and c["checkpoint"]:
        raise ValueError(f"policy={c['policy']} runs without a checkpoint; drop checkpoint= or use policy=ours")
    from pbrl.configs.checks import check_number, check_writable

    check_number(c, "episodes", int, 1)
    check_number(c, "seed", int, 0)
    check_number(c, "random_prob", float, 0.0, 1.0)
    check_number(c, "jpeg_quality", int, 1, 100)
    check_number(c, "chunk_size", int, 1)
    check_number(c, "step_seconds", float, 0.0)
    check_number(c, "env.max_steps", int, 1)
    check_number(c, "env.num_envs", int, 1)
    if c["image_format"] not in ("jpeg", "png"):
        raise ValueError(f"image_format must be jpeg or png, got {c['image_format']!r}")
    if c["compression"] not in ("zstd", "lz4", "none"):
        raise ValueError(f"compression must be zstd, lz4 or none, got {c['compression']!r}")
    out = Path(c["out"])
    if out.suffix != ".mcap":
        raise ValueError(f"out must be a .mcap file path, got {out}")
    if out.exists() and not c["overwrite"]:
        raise FileExistsError(f"{out} exists; pass overwrite=true or another out=")
    check_writable(out, "out")  # before the env is built, not after the episodes are rolled out
    if c["checkpoint"] and not Path(c["checkpoint"]).exists():
        raise FileNotFoundError(f"checkpoint {c['checkpoint']} does not exist")
    episode_weights(c["reward_weights"], None, 1)


def _build_policy(c: dict):
    """(env without w, policy, objectives, task, checkpoint info or None)."""
    from pbrl.envs.torchrl_env import make_env
    from pbrl.evaluation.evaluate import configured_env, env_overrides, eval_env_config, load_checkpoint_policy
    from pbrl.training.env_factory import make_policy_env, untrained_policy

    task = c["env"].get("task")
    if c["policy"] == "ours":
        bundle = load_checkpoint_policy(c["checkpoint"], task)
        env = make_policy_env(
            eval_env_config(bundle.env_config(**env_overrides(c["env"])), int(c["env"]["num_envs"])),
            bundle.actor_critic.recurrent_state_primer(),
        )
        ckpt = {"path": bundle.path, "sha256": bundle.sha256, "step": bundle.step, "config": bundle.config}
        return env, bundle.actor_critic.get_policy_operator(), tuple(bundle.objectives), bundle.task, ckpt
    task = task or "objectnav"
    env = make_env(configured_env(c["env"], task))
    objectives = tuple(navigation_env(env).OBJECTIVES)
    if c["policy"] == "random":
        policy = UniformLogits(env.action_spec)
    elif c["policy"] == "scripted":
        policy = ScriptedLogits(env, float(c["random_prob"]))
    else:
        env, ac = untrained_policy(env, c.get("model"), len(objectives))
        policy = ac.get_policy_operator()
    return env, policy, objectives, task, None


def record_episodes(cfg: dict) -> dict:
    """Check ``cfg``, build the policy, record ``episodes`` episodes to ``out``; returns what was written."""
    c = to_plain(cfg)
    check_record_config(c)
    env, policy, objectives, task, ckpt = _build_policy(c)
    nav = navigation_env(env)
    out = Path(c["out"])
    episodes = int(c["episodes"])
    batch = max(1, env.batch_size.numel())
    weights = episode_weights(c["reward_weights"], len(objectives), -(-episodes // batch))
    checkpoint = None if ckpt is None else {k: ckpt[k] for k in ("path", "sha256", "step")}
    info = {"record_config": json.dumps(c, default=str), "policy": c["policy"]}
    if ckpt is not None:
        info.update(checkpoint=json.dumps(checkpoint), training_config=json.dumps(ckpt["config"], default=str))
    recorder = EpisodeRecorder(
        out,
        task=task,
        objectives=objectives,
        target_categories=nav.target_categories,
        image_format=c["image_format"],
        jpeg_quality=int(c["jpeg_quality"]),
        compression=c["compression"],
        chunk_size=int(c["chunk_size"]),
        step_seconds=float(c["step_seconds"]),
        camera_height=nav.camera_height,
        dataset_info=info,
    )

    def write(result: EpisodeResult) -> None:
        recorder.write_episode(
            result.trajectory,
            house=nav.houses[result.index],
            metadata={
                "policy": c["policy"],
                "checkpoint": checkpoint,
                "seed": result.seed,
                "env_index": result.index,
                "deterministic": bool(c["deterministic"]),
            },
        )

    runner = EpisodeRunner(env, policy, objectives, deterministic=bool(c["deterministic"]), on_episode=write)
    seed, written = int(c["seed"]), 0
    try:
        with tqdm(total=episodes, desc=f"record → {out.name}", unit="episode") as bar:
            for i, w in enumerate(weights):
                n = min(batch, episodes - written)
                runner.run(w, n, seed=seed + i, progress=bar)
                written += n
    finally:
        recorder.close()
        env.close(raise_if_closed=False)
    sizes = out.stat().st_size
    return {
        "out": str(out),
        "episodes": written,
        "task": task,
        "objectives": list(objectives),
        "policy": c["policy"],
        "checkpoint": checkpoint,
        "bytes": sizes,
        "reward_weights": np.round(np.asarray(weights), 4).tolist()[:10],
    }
