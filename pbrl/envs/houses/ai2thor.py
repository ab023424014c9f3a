"""Real AI2-THOR houses (ProcTHOR / RoboTHOR / ArchitecTHOR / iTHOR) through ManiSkill's own
AI2-THOR scene builder.

``house_source='ai2thor'`` selects scenes from the list ManiSkill ships for each dataset
(``mani_skill/utils/scene_builder/ai2thor/metadata/<dataset>.json``: ProcTHOR 10k train / 1k val /
1k test, RoboTHOR 60 train / 15 val, split by the scene names). A house seed is an index into the
split's list. ManiSkill's builder (``ProcTHORSceneBuilder`` etc.) builds the visuals and physics;
:mod:`pbrl.envs.houses.ai2thor_extraction` reads the same scene into a :class:`House` so that our
grid, targets, sub-rewards and metrics sit on top, and the actors ManiSkill made are matched to
our object instances so that segmentation ids map to them.

Without the assets, the one error below says how to get them; there is no fallback.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pbrl.envs.houses.ai2thor_extraction import AI2THORHouse, AI2THORLayout, extract_house
from pbrl.envs.houses.generator import SUCCESS_DISTANCE, visible_goal_cells
from pbrl.envs.houses.scene_builder import BuiltHouse

DATASETS = ("ProcTHOR", "RoboTHOR", "ArchitecTHOR", "iTHOR")
PRESET_DATASETS = {"procthor": "ProcTHOR", "robothor": "RoboTHOR"}
SPLIT_TOKENS = {"train": "Train", "val": "Val", "test": "Test"}


def ai2thor_asset_dir() -> Path:
    import mani_skill

    return Path(mani_skill.ASSET_DIR) / "scene_datasets" / "ai2thor"


def check_ai2thor_assets(dataset: str = "ProcTHOR", root: Path | None = None) -> Path:
    """Return the dataset's scene-config folder, or raise FileNotFoundError saying how to get it."""
    if dataset not in DATASETS:
        raise ValueError(f"unknown AI2-THOR dataset {dataset!r}; known: {DATASETS}")
    root = Path(root) if root is not None else ai2thor_asset_dir()
    scenes = AI2THORLayout(root).scenes(dataset)
    if not scenes.is_dir():
        raise FileNotFoundError(
            f"house_source='ai2thor' needs ManiSkill's AI2-THOR scene assets, which are not at {root}. "
            "Download them with `python -m mani_skill.utils.download_asset AI2THOR` (about 10 GB; set "
            "MS_ASSET_DIR to put them elsewhere), or use house_source='procedural'."
        )
    return scenes


def dataset_for_preset(preset: str, dataset: str | None) -> str:
    """The AI2-THOR dataset of a house preset (procthor -> ProcTHOR, robothor -> RoboTHOR)."""
    if dataset is not None:
        return dataset
    if preset not in PRESET_DATASETS:
        raise ValueError(
            f"house preset {preset!r} has no AI2-THOR dataset; use preset procthor or robothor, "
            f"or pass ai2thor_dataset (one of {DATASETS})"
        )
    return PRESET_DATASETS[preset]


def scene_list(dataset: str) -> list[str]:
    """ManiSkill's list of scene files for a dataset, in its order (its build-config order)."""
    from mani_skill.utils.scene_builder.ai2thor.constants import SCENE_SOURCE_TO_DATASET
    from mani_skill.utils.scene_builder.ai2thor.scene_builder import DATASET_CONFIG_DIR

    meta = Path(DATASET_CONFIG_DIR) / SCENE_SOURCE_TO_DATASET[dataset].metadata_path
    return list(json.loads(meta.read_text())["scenes"])


def scene_split(scene_file: str) -> str:
    """train / val / test from the scene name (``ProcTHOR-Val-3``, ``FloorPlan_Train1_2``); scenes whose
    name carries no split (iTHOR) are all train."""
    name = Path(scene_file).name
    for split, token in SPLIT_TOKENS.items():
        if token in name:
            return split
    return "train"


class AI2THORHouseSource:
    """The houses of one AI2-THOR dataset: split lists, extraction (cached), and scene building
    through ManiSkill's builder for that dataset."""

    def __init__(
        self,
        dataset: str,
        target_categories,
        preset: str,
        grid_resolution: float = 0.05,
        agent_radius: float = 0.18,
        success_distance: float = SUCCESS_DISTANCE,
        root: Path | None = None,
    ):
        check_ai2thor_assets(dataset, root)
        self.dataset, self.preset = dataset, preset
        self.layout = AI2THORLayout(Path(root) if root is not None else ai2thor_asset_dir())
        self.target_categories = list(target_categories)
        self.grid_resolution, self.agent_radius, self.success_distance = grid_resolution, agent_radius, success_distance
        self.scenes = scene_list(dataset)
        self.splits = {s: [f for f in self.scenes if scene_split(f) == s] for s in SPLIT_TOKENS}
        self._cache: dict[tuple[str, int], AI2THORHouse] = {}

    def split_seeds(self, split: str) -> range:
        if not self.splits.get(split):
            raise ValueError(
                f"AI2-THOR dataset {self.dataset} has no {split!r} scenes; splits: "
                f"{sorted(s for s, v in self.splits.items() if v)}"
            )
        return range(len(self.splits[split]))

    def house(self, split: str, seed: int) -> AI2THORHouse:
        """The house of scene ``seed`` of ``split`` (targets no camera can see within the success
        distance from a reachable cell are left out, as for the paper's target instances)."""
        seeds = self.split_seeds(split)
        if not 0 <= seed < len(seeds):
            raise ValueError(f"AI2-THOR {self.dataset} {split} has {len(seeds)} scenes; seed {seed} is out of range")
        key = (split, int(seed))
        if key not in self._cache:
            house = extract_house(
                self.layout,
                self.dataset,
                self.splits[split][seed],
                self.target_categories,
                preset=self.preset,
                seed=int(seed),
                grid_resolution=self.grid_resolution,
                agent_radius=self.agent_radius,
            )
            house.objects = [
                o
                for o in house.objects
                if o.category not in self.target_categories or visible_goal_cells(house, o, self.success_distance).any()
            ]
            house.__dict__.pop("grid", None)  # the grid stays what the house's own geometry gives (as from JSON)
            self._cache[key] = house
        return self._cache[key]

    def build(self, env, houses: list[AI2THORHouse]) -> list[BuiltHouse]:
        """Build ``houses`` (one per sub-scene) with ManiSkill's AI2-THOR builder; return, per env, the
        actors of ``house.objects`` in order (one sub-scene's view each, for segmentation ids)."""
        from mani_skill.utils.scene_builder.ai2thor import variants
        from mani_skill.utils.structs import Actor

        if self.layout.root.resolve() != ai2thor_asset_dir().resolve():
            raise ValueError(
                f"ManiSkill's builder reads the assets under MS_ASSET_DIR ({ai2thor_asset_dir()}), "
                f"not {self.layout.root}; set MS_ASSET_DIR instead of passing another root"
            )
        bad = [i for i, h in enumerate(houses) if not isinstance(h, AI2THORHouse) or h.dataset != self.dataset]
        if bad:
            raise ValueError(
                f"house_source='ai2thor' builds {self.dataset} scenes only; house(s) {bad} are not "
                f"AI2THORHouse objects of that dataset"
            )
        builder = getattr(variants, f"{self.dataset}SceneBuilder")(env)
        configs = [c.config_file for c in builder.build_configs]
        builder.build([configs.index(h.scene_file) for h in houses])
        built = []
        for i, house in enumerate(houses):
            scene = json.loads((self.layout.scenes(house.dataset) / house.scene_file).read_text())
            actors = []
            for o in house.objects:  # ManiSkill names actor k of a scene "<template>_<k>"
                template = scene["object_instances"][o.id]["template_name"]
                shared = builder.scene_objects[f"env-{i}_{template}_{o.id}"]
                j = int(np.flatnonzero(shared._scene_idxs.cpu().numpy() == i)[0])
                actors.append(Actor.create_from_entities([shared._objs[j]], env.scene, shared._scene_idxs[j : j + 1]))
            built.append(BuiltHouse(house, actors))
        return built
