"""``pbrl train``: the Hydra app over ``pbrl/configs/train.yaml`` (works from an installed package:
configs are read from the ``pbrl.configs`` module, not from the working directory)."""

from __future__ import annotations

import os
import sys

import hydra
from omegaconf import DictConfig


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="train")
def _train_app(cfg: DictConfig) -> dict:
    os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")
    from pbrl.training.ppo import train

    summary = train(cfg)
    print(f"pbrl train: {summary['frames']} frames, {summary['updates']} updates; checkpoint {summary['checkpoint']}")
    return summary


def main(argv: list[str]) -> int:
    """Run the Hydra app with ``argv`` as its command line (``-m`` for multirun, ``--cfg job`` to print)."""
    saved = sys.argv
    sys.argv = ["pbrl train", *argv]
    try:
        _train_app()
    finally:
        sys.argv = saved
    return 0
