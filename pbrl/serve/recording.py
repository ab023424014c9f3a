"""The web interface's MCAP files: demonstrations and the trajectories behind answered comparisons,
written with :class:`pbrl.data.mcap_writer.EpisodeRecorder` (format: docs/mcap_format.md)."""

from __future__ import annotations

from pathlib import Path

from pbrl.serve.policy_runner import PolicyRunner, Trajectory


def record_trajectories(path: Path, trajectories: list[Trajectory], runner: PolicyRunner, source: str) -> Path:
    """Write ``trajectories`` (one episode each) to the MCAP file ``path``; ``source`` names the flow."""
    from pbrl.data.mcap_writer import EpisodeRecorder

    if not trajectories:
        raise ValueError("nothing to record: no trajectories")
    policy = runner.policy
    info = {
        "source": source,
        "checkpoint": policy.checkpoint or "none (randomly initialised policy)",
        "checkpoint_sha256": policy.sha256 or "",
    }
    with EpisodeRecorder(
        path,
        task=policy.task,
        objectives=policy.objectives,
        target_categories=runner.target_categories(),
        image_format="png",
        dataset_info=info,
    ) as rec:
        for t in trajectories:
            rec.write_episode(
                t.episode,
                house=t.house,
                metadata={
                    "source": source,
                    "episode_seed": t.episode_seed,
                    "goal": t.goal,
                    "policy_weights": t.weights.tolist(),
                    "checkpoint_sha256": policy.sha256,
                },
            )
    return path
