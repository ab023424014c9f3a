"""The paper's evaluation scenarios (Supp. B.2) with expert weights, read from
``pbrl/configs/scenarios/<task>.yaml``.

Each scenario plays one simulated user in the benchmarks: its expert weights are the user's w*
and the target the predictions are scored against (cosine similarity, GGI). Where the weights
come from is recorded in the file (``expert_weights_source``): ObjectNav's are ours, since the
paper does not publish its experts' weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from pbrl.modules.simplex import validate_weights

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"


@dataclass(frozen=True)
class Scenario:
    key: str
    name: str
    description: str
    expert_weights: np.ndarray
    objectives: tuple[str, ...]
    instruction: str | None = None


def load_scenarios(task: str = "objectnav", path: str | Path | None = None) -> list[Scenario]:
    """The scenarios of ``task`` ("objectnav" / "fleenav"), or of the YAML file at ``path``."""
    p = Path(path) if path is not None else CONFIG_DIR / "scenarios" / f"{task}.yaml"
    if not p.is_file():
        raise FileNotFoundError(f"no scenario file for task {task!r} at {p}")
    cfg = yaml.safe_load(p.read_text())
    objectives = tuple(cfg["objectives"])
    out = []
    for key, s in cfg["scenarios"].items():
        w = validate_weights(s["expert_weights"], len(objectives), name=f"expert_weights of {key!r}")
        out.append(
            Scenario(
                key=key,
                name=s["name"],
                description=s["description"],
                expert_weights=w,
                objectives=objectives,
                instruction=s.get("instruction"),
            )
        )
    return out
