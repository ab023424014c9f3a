"""Real AI2-THOR houses (ProcTHOR / RoboTHOR / ArchitecTHOR / iTHOR) through ManiSkill's own
AI2-THOR scene assets.

Status: only the asset check is implemented. Building the navigation grid and the target table
from those scenes is not done yet, so with the assets present ``load_ai2thor_houses`` stops with
an error that says so. It does not fall back to procedural houses.
"""

from __future__ import annotations

from pathlib import Path

DATASETS = ("ProcTHOR", "RoboTHOR", "ArchitecTHOR", "iTHOR")


def ai2thor_asset_dir() -> Path:
    from mani_skill import ASSET_DIR

    return Path(ASSET_DIR) / "scene_datasets" / "ai2thor"


def check_ai2thor_assets(dataset: str = "ProcTHOR") -> Path:
    """Return the dataset's scene-config folder, or raise FileNotFoundError saying how to get it."""
    if dataset not in DATASETS:
        raise ValueError(f"unknown AI2-THOR dataset {dataset!r}; known: {DATASETS}")
    root = ai2thor_asset_dir()
    scenes = root / "ai2thor-hab" / "configs" / "scenes" / dataset
    if not scenes.is_dir():
        raise FileNotFoundError(
            f"house_source='ai2thor' needs ManiSkill's AI2-THOR scene assets, which are not at {root}. "
            "Download them with `python -m mani_skill.utils.download_asset AI2THOR` (about 10 GB; set "
            "MS_ASSET_DIR to put them elsewhere), or use house_source='procedural'.")
    return scenes


def load_ai2thor_houses(env, dataset: str = "ProcTHOR"):
    check_ai2thor_assets(dataset)
    raise NotImplementedError(
        "AI2-THOR scenes were found, but pbrl does not yet build a navigation grid and target table from "
        "them, so this house source cannot be used yet; use house_source='procedural'.")
