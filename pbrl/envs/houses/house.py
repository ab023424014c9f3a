"""A house as plain data: rooms, walls, doors, object instances, plus its navigation grid.

World frame: x east, y north, z up, metres; the house footprint starts at (0, 0). Objects are
axis-aligned boxes after their yaw (multiples of 90 degrees). The grid (occupancy, obstacle
heights, reachability) is derived data: it is rebuilt from the geometry, never stored in JSON.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

HOUSE_FORMAT_VERSION = 1


@dataclass
class Room:
    """Axis-aligned rectangular room [x0, x1] x [y0, y1]."""

    id: int
    room_type: str
    x0: float
    y0: float
    x1: float
    y1: float
    floor_color: tuple[float, float, float]
    wall_color: tuple[float, float, float]

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass
class Wall:
    """A wall slab: axis-aligned box from (x0, y0) to (x1, y1) on the floor, z from z0 to z1."""

    room_id: int
    x0: float
    y0: float
    x1: float
    y1: float
    z0: float
    z1: float
    color: tuple[float, float, float]


@dataclass
class Door:
    """An opening of ``width`` centred at (x, y) in the wall between two rooms; axis 'x' or 'y' is
    the direction the wall runs."""

    room_a: int
    room_b: int
    x: float
    y: float
    width: float
    axis: str


@dataclass
class ObjectInstance:
    """One object: a target category or a piece of furniture.

    position is the centre of the object's bottom face; size is (x, y, z) extents after yaw.
    ``parent`` is the id of the receptacle it stands on (-1: the floor).
    """

    id: int
    category: str
    room_id: int
    position: tuple[float, float, float]
    yaw: float
    size: tuple[float, float, float]
    color: tuple[float, float, float]
    parent: int = -1

    @property
    def bbox_min(self) -> np.ndarray:
        p, s = np.asarray(self.position), np.asarray(self.size)
        return np.array([p[0] - s[0] / 2, p[1] - s[1] / 2, p[2]])

    @property
    def bbox_max(self) -> np.ndarray:
        p, s = np.asarray(self.position), np.asarray(self.size)
        return np.array([p[0] + s[0] / 2, p[1] + s[1] / 2, p[2] + s[2]])


@dataclass
class House:
    """A whole house. ``grid`` (occupancy, heights, reachable cells) is computed on first use."""

    seed: int
    preset: str
    width: float
    depth: float
    rooms: list[Room]
    walls: list[Wall]
    doors: list[Door]
    objects: list[ObjectInstance]
    target_categories: list[str]
    wall_height: float = 2.5
    lights: list[dict[str, Any]] = field(default_factory=list)
    grid_resolution: float = 0.05
    agent_radius: float = 0.18

    # ------------------------------------------------------------------ derived navigation data
    @cached_property
    def grid(self):
        from pbrl.envs.houses.grid import NavigationGrid

        return NavigationGrid.from_house(self)

    def targets(self, category: str | None = None) -> list[ObjectInstance]:
        """Target-category instances (of one category, or of every target category)."""
        cats = set(self.target_categories) if category is None else {category}
        return [o for o in self.objects if o.category in cats]

    def present_target_categories(self) -> list[str]:
        return sorted({o.category for o in self.targets()})

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["rooms"] = [asdict(r) for r in self.rooms]
        d["walls"] = [asdict(w) for w in self.walls]
        d["doors"] = [asdict(x) for x in self.doors]
        d["objects"] = [asdict(o) for o in self.objects]
        d["format_version"] = HOUSE_FORMAT_VERSION
        return d

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=1)
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "House":
        d = dict(d)
        d.pop("format_version", None)
        _require(d, cls, "house")
        d["rooms"] = [_build(Room, r, f"rooms[{i}]") for i, r in enumerate(d["rooms"])]
        d["walls"] = [_build(Wall, w, f"walls[{i}]") for i, w in enumerate(d["walls"])]
        d["doors"] = [_build(Door, x, f"doors[{i}]") for i, x in enumerate(d["doors"])]
        d["objects"] = [_build(ObjectInstance, o, f"objects[{i}]") for i, o in enumerate(d["objects"])]
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})

    @classmethod
    def from_json(cls, text_or_path: str | Path) -> "House":
        p = Path(text_or_path) if not str(text_or_path).lstrip().startswith("{") else None
        text = p.read_text() if p is not None else str(text_or_path)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"house JSON{f' {p}' if p else ''} does not parse: {e}") from e
        return cls.from_dict(data)


def _required_fields(klass) -> list[str]:
    from dataclasses import MISSING

    return [f.name for f in fields(klass) if f.default is MISSING and f.default_factory is MISSING]


def _require(d: dict, klass, where: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"house JSON: {where} must be an object, got {type(d).__name__}")
    missing = [n for n in _required_fields(klass) if n not in d]
    if missing:
        raise ValueError(f"house JSON: {where} is missing field(s) {missing}")


def _build(klass, d: dict, where: str):
    _require(d, klass, where)
    known = {f.name for f in fields(klass)}
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in known}
    return klass(**kw)
