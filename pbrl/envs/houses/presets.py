"""House presets and their seed splits.

``procthor``: 1-8 rooms, the 16 ProcTHOR ObjectNav targets, ~10k train seeds generated on demand
and disjoint validation / test seeds. ``robothor``: apartment-sized (3-5 rooms), the 12 RoboTHOR
targets, 60 train and 15 validation fixed houses. A split is just a list of seeds; the generator
makes the same house from the same (preset, seed) on every machine.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pbrl.envs.houses.categories import PROCTHOR_TARGETS, ROBOTHOR_TARGETS


@dataclass(frozen=True)
class HousePreset:
    name: str
    target_categories: tuple[str, ...]
    num_rooms: tuple[int, int]
    splits: dict
    wall_height: float = 2.5
    door_width: float = 0.9
    grid_resolution: float = 0.05
    agent_radius: float = 0.18
    area: tuple[float, float] | None = None  # m^2 (lo, hi): rooms of a draw outside it scale together into it
    clutter: bool = False  # small non-target objects on the receptacles (categories.ROOM_CLUTTER)
    layout_of: str | None = None  # draw this preset's houses (same seed, same layout), then the clutter
    # beside each door, a second, narrow one near the far corner of the same wall: a short cut past the
    # walls (where safety fires) beside the door in the open (generator._narrow_doors); 0 = none
    narrow_door_width: float = 0.0

    def seeds(self, split: str) -> range:
        if split not in self.splits:
            raise ValueError(f"house preset {self.name!r} has no split {split!r}; splits: {sorted(self.splits)}")
        return self.splits[split]


# Small houses for fast CPU experiments and CI: 1-3 rooms, the ProcTHOR categories, 62-72 m^2 (smaller fire the safety term too often).
_SMALL = HousePreset(
    "small",
    PROCTHOR_TARGETS,
    (1, 3),
    {"train": range(0, 10_000), "val": range(1_000_000, 1_001_000), "test": range(2_000_000, 2_001_000)},
    area=(62.0, 72.0),
)

PRESETS: dict[str, HousePreset] = {
    "procthor": HousePreset(
        "procthor",
        PROCTHOR_TARGETS,
        (1, 8),
        {"train": range(0, 10_000), "val": range(1_000_000, 1_001_000), "test": range(2_000_000, 2_001_000)},
    ),
    "robothor": HousePreset(
        "robothor",
        ROBOTHOR_TARGETS,
        (3, 5),
        {"train": range(3_000_000, 3_000_060), "val": range(3_100_000, 3_100_015)},
    ),
    "small": _SMALL,
    # "small" with clutter on the receptacles (books, plates, cups, ...): objects to see besides the targets.
    "small_clutter": dataclasses.replace(_SMALL, name="small_clutter", clutter=True, layout_of="small"),
    # "small" with narrow short cuts beside the doors: routes that trade safety for time (docs/houses.md).
    # Drawn like small's, but furniture keeps clear of the extra doors, so a seed gives another house.
    "small_shortcuts": dataclasses.replace(_SMALL, name="small_shortcuts", narrow_door_width=0.6),
}


def get_preset(name: str) -> HousePreset:
    if name not in PRESETS:
        raise ValueError(f"unknown house preset {name!r}; known presets: {sorted(PRESETS)}")
    return PRESETS[name]
