"""``pbrl record``: N episodes of a policy written to one MCAP file (layout: docs/mcap_format.md).

pbrl record checkpoint=runs/x/last.pt episodes=100
pbrl record policy=scripted task=fleenav episodes=5 env.house.preset=small
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from pbrl.commands import common


def check(c: dict) -> None:
    """The values, the output path and the checkpoint, before an env is built."""
    from pbrl.data.record import check_record_config
    from pbrl.envs.houses.presets import get_preset

    check_record_config(c)
    common.check_checkpoint_files(common.as_list(c["checkpoint"]))
    if c["env"]["house"].get("preset") is not None:
        get_preset(str(c["env"]["house"]["preset"]))


def run(c: dict) -> dict:
    """Record, say on stderr what was written, return the result (also the demo's record stage)."""
    from pbrl.data.record import record_episodes

    result = record_episodes(c)
    print(
        f"pbrl record: wrote {result['episodes']} episodes to {result['out']} ({result['bytes'] / 1e6:.2f} MB)",
        file=sys.stderr,
        flush=True,
    )
    return result


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="record")
def app(cfg: DictConfig) -> None:
    common.print_result(run(common.start(cfg)))


def main(argv: list[str]) -> int:
    return common.run_app(app, "record", argv)
