"""What the training tests share: a ``pbrl train experiment=smoke`` run in a folder, and its summary."""

import json
from pathlib import Path

from pbrl.cli import main as pbrl

GRID = ["env.backend=grid", "env.num_envs=4", "env.max_steps=12"]  # episodes end inside a 32-step batch


def train_smoke(run_dir: Path, *overrides: str) -> dict:
    """Train the smoke preset into ``run_dir`` (no progress bar); its ``summary.json``."""
    pbrl(["train", "experiment=smoke", f"hydra.run.dir={run_dir}", "logging.progress=false", *overrides])
    return json.loads((Path(run_dir) / "summary.json").read_text())
