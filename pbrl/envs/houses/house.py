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
    def from_dict(cls, d: dict[str, Any]) -> House:
        """A house from its JSON dict, every field checked: required fields present, types (numbers
        finite, ints integral, colours/positions/sizes 3 numbers), sizes positive, ``format_version``
        one this code reads. Errors are ``ValueError`` naming the field (``rooms[2].x1``)."""
        if not isinstance(d, dict):
            raise ValueError(f"house JSON: the house must be an object, got {type(d).__name__}")
        d = dict(d)
        version = d.pop("format_version", HOUSE_FORMAT_VERSION)
        if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= HOUSE_FORMAT_VERSION:
            raise ValueError(
                f"house JSON: format_version {version!r} is not one this pbrl reads (1..{HOUSE_FORMAT_VERSION})"
            )
        _require(d, cls, "house")
        for key, klass in (("rooms", Room), ("walls", Wall), ("doors", Door), ("objects", ObjectInstance)):
            if not isinstance(d[key], list):
                raise ValueError(f"house JSON: {key} must be a list, got {type(d[key]).__name__}")
            d[key] = [_build(klass, r, f"{key}[{i}]") for i, r in enumerate(d[key])]
        kw = _checked_fields(cls, d, "house", skip=("rooms", "walls", "doors", "objects"))
        kw.update({k: d[k] for k in ("rooms", "walls", "doors", "objects")})
        house = cls(**kw)
        for name in ("width", "depth", "wall_height", "grid_resolution", "agent_radius"):
            if not getattr(house, name) > 0:
                raise ValueError(f"house JSON: {name} must be > 0, got {getattr(house, name)}")
        if house.width * house.depth / house.grid_resolution**2 > 1e8:
            raise ValueError(
                f"house JSON: a {house.width} x {house.depth} m house at grid_resolution "
                f"{house.grid_resolution} m would need over 1e8 grid cells"
            )
        for i, door in enumerate(house.doors):
            if door.axis not in ("x", "y"):
                raise ValueError(f"house JSON: doors[{i}].axis must be 'x' or 'y', got {door.axis!r}")
        for i, o in enumerate(house.objects):
            if any(v < 0 for v in o.size):
                raise ValueError(f"house JSON: objects[{i}].size must be non-negative, got {list(o.size)}")
        return house

    @classmethod
    def from_json(cls, text_or_path: str | Path) -> House:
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
    return klass(**_checked_fields(klass, d, where))


def _number(v, where: str, integer: bool = False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"house JSON: {where} must be a number, got {type(v).__name__} {_short(v)}")
    if not np.isfinite(v):
        raise ValueError(f"house JSON: {where} must be finite, got {v}")
    if integer:
        if isinstance(v, float) and not v.is_integer():
            raise ValueError(f"house JSON: {where} must be an integer, got {v}")
        return int(v)
    return float(v)


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_value(annotation: str, v, where: str):
    """``v`` as the dataclass field type ``annotation`` (the annotation string) or ValueError."""
    a = annotation.replace(" ", "")
    if a == "int":
        return _number(v, where, integer=True)
    if a == "float":
        return _number(v, where)
    if a == "str":
        if not isinstance(v, str):
            raise ValueError(f"house JSON: {where} must be a string, got {type(v).__name__} {_short(v)}")
        return v
    if a.startswith("tuple[float"):
        n = a.count("float")
        if not isinstance(v, (list, tuple)) or len(v) != n:
            raise ValueError(f"house JSON: {where} must be a list of {n} numbers, got {_short(v)}")
        return tuple(_number(x, f"{where}[{i}]") for i, x in enumerate(v))
    if a == "list[str]":
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ValueError(f"house JSON: {where} must be a list of strings, got {_short(v)}")
        return list(v)
    if a.startswith("list[dict"):
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            raise ValueError(f"house JSON: {where} must be a list of objects, got {_short(v)}")
        return [dict(x) for x in v]
    return tuple(v) if isinstance(v, list) else v


def _checked_fields(klass, d: dict, where: str, skip=()) -> dict:
    """The known fields of ``d`` checked against ``klass``'s annotations (unknown keys are ignored)."""
    return {
        f.name: _check_value(str(f.type), d[f.name], f"{where}.{f.name}" if where != "house" else f.name)
        for f in fields(klass)
        if f.name in d and f.name not in skip
    }
