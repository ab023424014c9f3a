"""Extraction of a pbrl :class:`House` from one AI2-THOR scene in ManiSkill's asset format.

ManiSkill's AI2-THOR assets (``python -m mani_skill.utils.download_asset AI2THOR``) are the
habitat conversion of the AI2-THOR datasets (hssd/ai2thor-hab). One scene is a
``<name>.scene_instance.json`` with a ``stage_instance`` (one GLB holding floors, walls and
ceilings) and ``object_instances`` (a GLB template each, with a Y-up ``translation`` and a wxyz
``rotation``); an object's ``<template>.object_config.json`` holds its ``semantic_id``, and
``object_semantic_id_mapping.json`` maps AI2-THOR object types to those ids. Nothing in it names
rooms, walls or doors, so they are recovered from the geometry:

* the stage is posed exactly as ManiSkill's builder poses it, horizontal slices through it at
  agent height give the wall raster, its floor-level upward faces the floor raster (cells off the
  floor count as obstacles, so the outside of the house is never reachable);
* each object's box is the world AABB of its mesh under its pose (the same pose ManiSkill uses);
  AI2-THOR object types map to the preset's target categories by name;
* door objects (``Doorway``/``Doorframe``/``Door``) become door openings, not obstacles;
* rooms are the connected floor regions between walls and doors (split where the stage uses
  different floor meshes), their type voted by the furniture in them.

The result is an :class:`AI2THORHouse` in a house frame that starts at (0, 0) on the floor, so the
grid, targets, sub-rewards and metrics work unchanged; ``origin`` is where that frame lies in the
world ManiSkill builds.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import transforms3d
from scipy import ndimage
from tqdm import tqdm

from pbrl.envs.houses.categories import CATEGORIES, PROCTHOR_TARGETS
from pbrl.envs.houses.house import Door, House, ObjectInstance, Room, Wall

# AI2-THOR object types that are door openings (never obstacles).
DOOR_TYPES = ("Doorway", "Doorframe", "Door")
# AI2-THOR object types -> pbrl category. The paper's targets are AI2-THOR type names already;
# every other type keeps its own name (furniture, not a target).
TYPE_TO_CATEGORY: dict[str, str] = {c: c for c in PROCTHOR_TARGETS}
# Furniture that tells a room's type (ProcTHOR has exactly these four room types).
ROOM_TYPE_VOTES: dict[str, tuple[str, ...]] = {
    "kitchen": (
        "Fridge",
        "CounterTop",
        "StoveBurner",
        "StoveKnob",
        "Microwave",
        "Toaster",
        "CoffeeMachine",
        "DiningTable",
    ),
    "bathroom": (
        "Toilet",
        "ShowerHead",
        "ShowerDoor",
        "ShowerCurtain",
        "Bathtub",
        "BathtubBasin",
        "ToiletPaperHanger",
        "TowelHolder",
        "HandTowelHolder",
    ),
    "bedroom": ("Bed", "Dresser"),
    "living_room": ("Sofa", "Television", "TVStand", "ArmChair", "CoffeeTable"),
}
NEUTRAL_COLOR = (0.6, 0.6, 0.6)

_Y_UP_TO_Z_UP = transforms3d.quaternions.axangle2quat([1, 0, 0], math.radians(90))


@dataclass
class AI2THORHouse(House):
    """A :class:`House` extracted from an AI2-THOR scene; ``origin`` = world (x, y, z) of the house
    frame's (0, 0, 0) in the scene ManiSkill builds (z: the floor)."""

    dataset: str = ""
    scene_file: str = ""  # relative to the dataset's scene folder, as listed in ManiSkill's metadata
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class AI2THORLayout:
    """Where ManiSkill keeps the AI2-THOR assets below ``root`` (``<ASSET_DIR>/scene_datasets/ai2thor``)."""

    root: Path

    def scenes(self, dataset: str) -> Path:
        return self.root / "ai2thor-hab" / "configs" / "scenes" / dataset

    def stage_glb(self, template: str) -> Path:
        return self.root / "ai2thor-hab" / "assets" / f"{template}.glb"

    def semantic_mapping(self) -> Path:
        return self.root / "ai2thor-hab" / "configs" / "object_semantic_id_mapping.json"

    def object_config(self, template: str) -> Path:
        return self.root / "ai2thorhab-uncompressed" / "configs" / f"{template}.object_config.json"

    def object_glb(self, template: str) -> Path:
        return self.root / "ai2thorhab-uncompressed" / "assets" / f"{template}.glb"


# ---------------------------------------------------------------------------------- poses
def stage_rotation(dataset: str) -> np.ndarray:
    """The stage's rotation as ManiSkill's builder applies it (ProcTHOR stages carry an extra yaw)."""
    q = _Y_UP_TO_Z_UP
    if dataset == "ProcTHOR":
        q = transforms3d.quaternions.qmult(q, transforms3d.quaternions.axangle2quat([0, -1, 0], math.radians(90)))
    return transforms3d.quaternions.quat2mat(q)


def object_pose(instance: dict) -> tuple[np.ndarray, np.ndarray]:
    """(rotation matrix, position) of an object instance in ManiSkill's Z-up world."""
    t, q = instance["translation"], instance["rotation"]
    rot = transforms3d.quaternions.quat2mat(transforms3d.quaternions.qmult(_Y_UP_TO_Z_UP, list(q)))
    return rot, np.array([t[0], -t[2], t[1]], np.float64)


# ---------------------------------------------------------------------------------- meshes
def _read_json(path: Path, what: str):
    if not path.is_file():
        raise FileNotFoundError(f"AI2-THOR {what} not found: {path}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"AI2-THOR {what} {path} does not parse: {e}") from e


def load_glb(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices [V, 3], faces [F, 3]) of every mesh in a GLB, node transforms applied."""
    import trimesh

    if not path.is_file():
        raise FileNotFoundError(f"AI2-THOR mesh not found: {path}")
    loaded = trimesh.load(str(path))
    if isinstance(loaded, trimesh.Trimesh):
        return [(np.asarray(loaded.vertices, np.float64), np.asarray(loaded.faces, np.int64))]
    meshes = []
    for node in loaded.graph.nodes_geometry:
        transform, geom = loaded.graph[node]
        g = loaded.geometry[geom]
        if not hasattr(g, "faces"):
            continue
        v = np.asarray(g.vertices, np.float64) @ transform[:3, :3].T + transform[:3, 3]
        meshes.append((v, np.asarray(g.faces, np.int64)))
    return meshes


# ---------------------------------------------------------------------------------- rasters
class _Raster:
    """Cells of the house frame: cell (r, c) covers x in [x0 + c res, ...), y in [y0 + r res, ...)."""

    def __init__(self, x0: float, y0: float, shape: tuple[int, int], res: float):
        self.x0, self.y0, self.shape, self.res = x0, y0, shape, res

    def cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = np.floor((xy[:, 0] - self.x0) / self.res).astype(np.int64)
        r = np.floor((xy[:, 1] - self.y0) / self.res).astype(np.int64)
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        return r[ok], c[ok]

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        rr, cc = np.mgrid[0 : self.shape[0], 0 : self.shape[1]]
        return self.x0 + (cc + 0.5) * self.res, self.y0 + (rr + 0.5) * self.res

    def fill_triangles(self, tris: np.ndarray) -> np.ndarray:
        """bool raster: cells whose centre lies in any of the 2-D triangles [T, 3, 2]."""
        out = np.zeros(self.shape, bool)
        for a, b, c in tris:
            lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
            c0, c1 = int(np.floor((lo[0] - self.x0) / self.res)), int(np.ceil((hi[0] - self.x0) / self.res))
            r0, r1 = int(np.floor((lo[1] - self.y0) / self.res)), int(np.ceil((hi[1] - self.y0) / self.res))
            c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, self.shape[1]), min(r1, self.shape[0])
            if c0 >= c1 or r0 >= r1:
                continue
            rr, cc = np.mgrid[r0:r1, c0:c1]
            px, py = self.x0 + (cc + 0.5) * self.res, self.y0 + (rr + 0.5) * self.res
            d1 = (px - b[0]) * (a[1] - b[1]) - (a[0] - b[0]) * (py - b[1])
            d2 = (px - c[0]) * (b[1] - c[1]) - (b[0] - c[0]) * (py - c[1])
            d3 = (px - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (py - a[1])
            eps = 1e-12
            inside = ~(((d1 < -eps) | (d2 < -eps) | (d3 < -eps)) & ((d1 > eps) | (d2 > eps) | (d3 > eps)))
            out[r0:r1, c0:c1] |= inside
        return out

    def mark_segments(self, seg: np.ndarray) -> np.ndarray:
        """bool raster: cells touched by the 2-D segments [S, 2, 2] (sampled every res/4)."""
        out = np.zeros(self.shape, bool)
        if len(seg) == 0:
            return out
        length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        n = np.maximum(np.ceil(length / (self.res / 4)).astype(np.int64), 1) + 1
        idx = np.repeat(np.arange(len(seg)), n)
        t = np.concatenate([np.linspace(0, 1, k) for k in n])
        pts = seg[idx, 0] + t[:, None] * (seg[idx, 1] - seg[idx, 0])
        out[self.cells(pts)] = True
        return out


def slice_segments(tris: np.ndarray, z: float) -> np.ndarray:
    """2-D segments [S, 2, 2] where the plane at height z cuts the triangles [T, 3, 3]."""
    d = tris[..., 2] - z
    above = d > 0
    crossing = above.any(1) & ~above.all(1)
    tris, d = tris[crossing], d[crossing]
    pts = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        di, dj = d[:, i], d[:, j]
        cut = (di > 0) != (dj > 0)
        t = np.where(cut, di / np.where(cut, di - dj, 1.0), np.nan)
        pts.append(tris[:, i, :2] + t[:, None] * (tris[:, j, :2] - tris[:, i, :2]))
    pts = np.stack(pts, 1)  # [S, 3, 2], exactly two finite per triangle
    ok = np.isfinite(pts[..., 0])
    keep = ok.sum(1) == 2
    return pts[keep][ok[keep]].reshape(-1, 2, 2)


def _boxes_from_mask(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover a bool raster exactly with rectangles (r0, r1, c0, c1): row runs merged downwards."""
    boxes, active = [], {}
    for r in range(mask.shape[0] + 1):
        runs = set()
        if r < mask.shape[0]:
            row = np.concatenate([[False], mask[r], [False]])
            edges = np.flatnonzero(row[1:] != row[:-1])
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])}
        for run in list(active):
            if run not in runs:
                boxes.append((active.pop(run), r, *run))
        for run in runs:
            active.setdefault(run, r)
    return boxes


# ---------------------------------------------------------------------------------- extraction
def extract_house(
    layout: AI2THORLayout,
    dataset: str,
    scene_file: str,
    target_categories,
    preset: str = "ai2thor",
    seed: int = 0,
    grid_resolution: float = 0.05,
    agent_radius: float = 0.18,
    agent_height: float = 1.0,
    margin: float = 0.25,
) -> AI2THORHouse:
    """Read one scene (``scene_file`` relative to the dataset's scene folder) into an AI2THORHouse.

    ``agent_height``: stage geometry below it blocks the base; objects whose bottom is above it
    (lamps, wall cabinets) are left out unless they are targets.
    """
    path = layout.scenes(dataset) / scene_file
    scene = _read_json(path, "scene")
    try:
        stage = scene["stage_instance"]["template_name"]
        instances = scene["object_instances"]
    except (KeyError, TypeError) as e:
        raise ValueError(
            f"AI2-THOR scene {path} lacks {e}; expected 'stage_instance.template_name' and 'object_instances'"
        ) from e
    res = grid_resolution

    # ---- stage: floor level, floor and wall rasters
    rot = stage_rotation(dataset)
    meshes = [(v @ rot.T, f) for v, f in load_glb(layout.stage_glb(stage))]
    tris_all = [v[f] for v, f in meshes]
    normals = [np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]) for t in tris_all]
    # upward faces; if the stage has none (flipped winding), horizontal faces of either side
    flat = [(n[:, 2] > 0.9 * np.linalg.norm(n, axis=1)) & (np.linalg.norm(n, axis=1) > 0) for n in normals]
    if not any(f.any() for f in flat):
        flat = [(np.abs(n[:, 2]) > 0.9 * np.linalg.norm(n, axis=1)) & (np.linalg.norm(n, axis=1) > 0) for n in normals]
    floor_z = _floor_level(tris_all, normals, flat, path)
    floor_tris = [t[u & (np.abs(t[..., 2] - floor_z).max(1) < 0.03)] for t, u in zip(tris_all, flat)]
    pts = np.concatenate([t.reshape(-1, 3) for t in floor_tris])[:, :2]
    x0 = math.floor((pts[:, 0].min() - margin) / res) * res
    y0 = math.floor((pts[:, 1].min() - margin) / res) * res
    shape = (
        int(math.ceil((pts[:, 1].max() + margin - y0) / res)),
        int(math.ceil((pts[:, 0].max() + margin - x0) / res)),
    )
    raster = _Raster(x0, y0, shape, res)
    floor_id = np.zeros(shape, np.int64)  # 0: no floor; k: floor mesh k
    for k, t in enumerate(floor_tris, 1):
        if len(t):
            floor_id[raster.fill_triangles(t[..., :2]) & (floor_id == 0)] = k
    everything = np.concatenate(tris_all)
    ceiling = float(everything[..., 2].max()) - floor_z
    wall_top = np.zeros(shape, np.float32)  # top of the highest slice through each cell
    blocking = np.zeros(shape, bool)  # cut by a slice below agent height
    for h in np.arange(0.1, max(ceiling - 0.05, agent_height), 0.2):
        hit = raster.mark_segments(slice_segments(everything, floor_z + h))
        wall_top[hit] = np.maximum(wall_top[hit], min(h + 0.1, max(ceiling, agent_height)))
        if h < agent_height:
            blocking |= hit

    # ---- objects
    mapping = _read_json(layout.semantic_mapping(), "object_semantic_id_mapping")
    type_of_id = {int(v): k for k, v in mapping.items()}
    boxes, types = [], []
    for k, inst in enumerate(tqdm(instances, desc=f"extract {Path(scene_file).name}", leave=False, disable=None)):
        template = inst.get("template_name") if isinstance(inst, dict) else None
        if template is None or "translation" not in inst or "rotation" not in inst:
            raise ValueError(f"AI2-THOR scene {path}: object_instances[{k}] needs template_name, translation, rotation")
        cfg = _read_json(layout.object_config(template), "object config")
        if "semantic_id" not in cfg:
            raise ValueError(f"AI2-THOR object config {layout.object_config(template)} has no 'semantic_id'")
        types.append(type_of_id.get(int(cfg["semantic_id"]), f"semantic_{cfg['semantic_id']}"))
        r, p = object_pose(inst)
        v = np.concatenate([m[0] for m in _object_vertices(layout.object_glb(template))]) @ r.T + p
        boxes.append((v.min(0), v.max(0)))

    off = np.array([x0, y0, floor_z])
    doors_raw, objects = [], []
    for k, ((lo, hi), typ) in enumerate(zip(boxes, types)):
        lo, hi = lo - off, hi - off
        if typ in DOOR_TYPES:
            doors_raw.append((lo, hi))
            continue
        category = TYPE_TO_CATEGORY.get(typ, typ)
        is_target = category in target_categories
        if lo[2] > agent_height and not is_target:
            continue
        colors = CATEGORIES[category].colors if category in CATEGORIES else (NEUTRAL_COLOR,)
        objects.append(
            ObjectInstance(
                id=k,
                category=category,
                room_id=-1,
                position=tuple(float(x) for x in ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2])),
                yaw=0.0,
                size=tuple(float(x) for x in hi - lo),
                color=tuple(colors[0]),
            )
        )
    _assign_parents(objects)

    # ---- door openings cut walls out of nothing, but split rooms; rooms from the floor regions
    door_mask = np.zeros(shape, bool)
    for lo, hi in doors_raw:
        c0, c1 = int(np.floor(lo[0] / res)), int(np.ceil(hi[0] / res))
        r0, r1 = int(np.floor(lo[1] / res)), int(np.ceil(hi[1] / res))
        door_mask[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)] = True
    rooms, room_label = _rooms(floor_id, blocking, door_mask, objects, res)
    for o in objects:
        o.room_id = _room_at(room_label, o.position[0], o.position[1], res)
    doors = [_door(lo, hi, room_label, res) for lo, hi in doors_raw]

    # ---- walls: every blocking stage cell and every cell off the floor, as exact cell boxes
    walls = []
    off_floor = floor_id == 0
    for top in np.unique(wall_top[blocking & ~off_floor]):
        walls += _cell_walls(blocking & ~off_floor & (wall_top == top), res, float(top), (0.75, 0.75, 0.72), 0)
    walls += _cell_walls(off_floor, res, float(max(ceiling, agent_height)), (0.3, 0.3, 0.3), -1)

    return AI2THORHouse(
        seed=seed,
        preset=preset,
        width=shape[1] * res,
        depth=shape[0] * res,
        rooms=rooms,
        walls=walls,
        doors=doors,
        objects=objects,
        target_categories=list(target_categories),
        wall_height=float(max(ceiling, agent_height)),
        grid_resolution=res,
        agent_radius=agent_radius,
        dataset=dataset,
        scene_file=scene_file,
        origin=(float(x0), float(y0), float(floor_z)),
    )


_VERTEX_CACHE: dict[str, list] = {}


def _object_vertices(path: Path) -> list:
    key = str(path)
    if key not in _VERTEX_CACHE:
        if len(_VERTEX_CACHE) > 4096:
            _VERTEX_CACHE.clear()
        _VERTEX_CACHE[key] = load_glb(path)
    return _VERTEX_CACHE[key]


def _floor_level(tris, normals, flat, path) -> float:
    """Height of the floor: the lowest horizontal level holding at least half the largest level's area
    (the ceiling and a roof hold as much, but lie higher)."""
    z = np.concatenate([t[u][..., 2].mean(1) for t, u in zip(tris, flat)])
    area = np.concatenate([np.linalg.norm(n[u], axis=1) / 2 for n, u in zip(normals, flat)])
    if len(z) == 0:
        raise ValueError(f"AI2-THOR scene {path}: its stage has no horizontal floor")
    levels = np.round(z, 2)
    uniq, inv = np.unique(levels, return_inverse=True)
    per_level = np.bincount(inv, weights=area)
    return float(uniq[np.flatnonzero(per_level >= 0.5 * per_level.max())[0]])


def _assign_parents(objects: list[ObjectInstance]) -> None:
    """An object above the floor stands on the smallest larger object under its centre whose top is
    at its bottom (within 0.15 m below to 0.05 m above): it is then no obstacle of its own, as on
    procedural receptacles. Objects inside a closed one (a mug in a fridge) get no parent, so the
    container occludes them."""
    for o in objects:
        if o.position[2] < 0.02:
            continue
        best, best_area = -1, np.inf
        for p in objects:
            if p is o:
                continue
            lo, hi = p.bbox_min, p.bbox_max
            inside = lo[0] <= o.position[0] <= hi[0] and lo[1] <= o.position[1] <= hi[1]
            if inside and o.position[2] - 0.15 <= hi[2] <= o.position[2] + 0.05:
                area = p.size[0] * p.size[1]
                if area > o.size[0] * o.size[1] and area < best_area:
                    best, best_area = p.id, area
        o.parent = best
    # a chain (apple on plate on table) keeps pointing one level down; cycles are impossible
    # because a parent's footprint is strictly larger.


def _rooms(floor_id, blocking, door_mask, objects, res):
    """Rooms: 4-connected floor regions (per floor mesh) between walls and doors, ≥ 0.5 m²."""
    free = (floor_id > 0) & ~blocking & ~door_mask
    label = np.zeros(floor_id.shape, np.int64)
    rooms = []
    for k in np.unique(floor_id[free]):
        lab, n = ndimage.label(free & (floor_id == k))
        for j in range(1, n + 1):
            cells = lab == j
            if cells.sum() * res * res < 0.5:
                continue
            rid = len(rooms)
            label[cells] = rid + 1
            rr, cc = np.nonzero(cells)
            rooms.append(
                Room(
                    id=rid,
                    room_type="",
                    x0=float(cc.min() * res),
                    y0=float(rr.min() * res),
                    x1=float((cc.max() + 1) * res),
                    y1=float((rr.max() + 1) * res),
                    floor_color=NEUTRAL_COLOR,
                    wall_color=(0.75, 0.75, 0.72),
                )
            )
    for room in rooms:
        votes = {t: 0 for t in ROOM_TYPE_VOTES}
        for o in objects:
            if _room_at(label, o.position[0], o.position[1], res) == room.id:
                for t, cats in ROOM_TYPE_VOTES.items():
                    votes[t] += o.category in cats
        room.room_type = max(votes, key=lambda t: (votes[t], t == "living_room"))
    return rooms, label


def _room_at(label, x, y, res) -> int:
    r, c = int(y / res), int(x / res)
    if 0 <= r < label.shape[0] and 0 <= c < label.shape[1]:
        return int(label[r, c]) - 1
    return -1


def _door(lo, hi, label, res) -> Door:
    """A door opening from its object's box: the wall runs along the box's longer side."""
    x, y = float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2)
    axis = "x" if hi[0] - lo[0] >= hi[1] - lo[1] else "y"
    width = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    step = max(float(min(hi[0] - lo[0], hi[1] - lo[1])) / 2, 0.0) + 0.3
    a, b = ((x, y - step), (x, y + step)) if axis == "x" else ((x - step, y), (x + step, y))
    return Door(room_a=_room_at(label, *a, res), room_b=_room_at(label, *b, res), x=x, y=y, width=width, axis=axis)


def _cell_walls(mask, res, top, color, room_id) -> list[Wall]:
    return [
        Wall(room_id=room_id, x0=c0 * res, y0=r0 * res, x1=c1 * res, y1=r1 * res, z0=0.0, z1=top, color=color)
        for r0, r1, c0, c1 in _boxes_from_mask(mask)
    ]
