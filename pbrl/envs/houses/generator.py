"""Seeded procedural house generator, in the spirit of ProcTHOR.

1. Floor plan: room types and target areas are drawn, then the footprint rectangle is split
   recursively (area-balanced binary space partition) into one rectangle per room.
2. Doors: one per split, between two rooms facing each other across the split line (so every room
   is connected), plus a few extra doors between other neighbours.
3. Walls: each room gets its own wall strips (so walls take the room's colour on its side), with
   the door openings cut out and a lintel above each door.
4. Furniture by room type, against walls or free-standing, away from doors; small objects on
   receptacle tops or, less often, on the floor.
5. Validation: every door must stay passable; target instances that are not reachable and visible
   from some reachable cell are removed (as the release counts only such instances).

The same (preset, seed) always gives the same house.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from pbrl.envs.houses.categories import (
    CATEGORIES, FLOOR_COLORS, OTHER_ROOM_PROBABILITY, ROOM_FURNITURE, ROOM_SMALL_OBJECTS, WALL_COLORS,
)
from pbrl.envs.houses.house import Door, House, ObjectInstance, Room, Wall
from pbrl.envs.houses.presets import HousePreset, get_preset

WALL_THICKNESS = 0.05  # per room side; a wall between two rooms is twice this
SNAP = 0.25
DOOR_HEIGHT = 2.1
DOOR_MARGIN = 0.25
SUCCESS_DISTANCE = 1.0
ROOM_AREA = {"living_room": (14.0, 28.0), "kitchen": (9.0, 18.0), "bedroom": (9.0, 18.0), "bathroom": (4.5, 8.0)}
MIN_SIDE = {"living_room": 2.5, "kitchen": 2.5, "bedroom": 2.5, "bathroom": 2.0}
MAX_SIDE = 7.5


class _Retry(Exception):
    """This draw failed a constraint; draw again from the same stream."""


def generate_house(seed: int, preset: str | HousePreset = "procthor", max_attempts: int = 200) -> House:
    """Generate the house of ``seed`` under ``preset`` (deterministic)."""
    p = get_preset(preset) if isinstance(preset, str) else preset
    rng = np.random.default_rng([int(seed), zlib.crc32(p.name.encode())])
    n = int(rng.integers(p.num_rooms[0], p.num_rooms[1] + 1))  # drawn once: retries must not bias it
    for attempt in range(max_attempts):
        try:
            return _generate(rng, int(seed), p, max(p.num_rooms[0], n - attempt // 50))
        except _Retry:
            continue
    raise RuntimeError(f"could not generate a valid house for seed {seed} of preset {p.name!r}")


# ---------------------------------------------------------------------------------------- plan
def _room_types(rng, n: int) -> list[str]:
    if n == 1:
        return [str(rng.choice(["living_room", "kitchen", "bedroom"], p=[0.5, 0.25, 0.25]))]
    if n == 2:
        return ["living_room", str(rng.choice(["kitchen", "bedroom"]))]
    rest = n - 2
    bath = max(1, int(round(rest / 3)))
    return ["living_room", "kitchen"] + ["bedroom"] * (rest - bath) + ["bathroom"] * bath


def _snap(v: float) -> float:
    return round(v / SNAP) * SNAP


def _partition(rng, rect, rooms, out):
    """Split ``rect`` (x0, y0, x1, y1) among ``rooms`` [(type, area)]; append leaves to ``out``
    and return the split tree as nested tuples for door placement."""
    x0, y0, x1, y1 = rect
    if len(rooms) == 1:
        t = rooms[0][0]
        w, h = x1 - x0, y1 - y0
        if min(w, h) < MIN_SIDE[t] - 1e-6 or max(w, h) > MAX_SIDE + 1e-6:
            raise _Retry
        out.append((t, rect))
        return len(out) - 1
    order = [rooms[i] for i in rng.permutation(len(rooms))]
    areas = np.cumsum([a for _, a in order])
    k = int(np.argmin(np.abs(areas[:-1] - areas[-1] / 2))) + 1
    frac = areas[k - 1] / areas[-1]
    if (x1 - x0) >= (y1 - y0):
        cut = _snap(x0 + frac * (x1 - x0))
        if not (x0 < cut < x1):
            raise _Retry
        a, b = (x0, y0, cut, y1), (cut, y0, x1, y1)
        axis, line = "y", cut
    else:
        cut = _snap(y0 + frac * (y1 - y0))
        if not (y0 < cut < y1):
            raise _Retry
        a, b = (x0, y0, x1, cut), (x0, cut, x1, y1)
        axis, line = "x", cut
    left = _partition(rng, a, order[:k], out)
    right = _partition(rng, b, order[k:], out)
    return (left, right, axis, line)


def _leaves(tree):
    if isinstance(tree, int):
        return [tree]
    return _leaves(tree[0]) + _leaves(tree[1])


def _shared_interval(ra: Room, rb: Room):
    """(axis, line, lo, hi) of the wall two rooms share, or None."""
    eps = 1e-6
    if abs(ra.x1 - rb.x0) < eps or abs(rb.x1 - ra.x0) < eps:
        line = ra.x1 if abs(ra.x1 - rb.x0) < eps else ra.x0
        lo, hi = max(ra.y0, rb.y0), min(ra.y1, rb.y1)
        return ("y", line, lo, hi) if hi - lo > eps else None
    if abs(ra.y1 - rb.y0) < eps or abs(rb.y1 - ra.y0) < eps:
        line = ra.y1 if abs(ra.y1 - rb.y0) < eps else ra.y0
        lo, hi = max(ra.x0, rb.x0), min(ra.x1, rb.x1)
        return ("x", line, lo, hi) if hi - lo > eps else None
    return None


def _make_door(rng, ra: Room, rb: Room, width: float) -> Door | None:
    shared = _shared_interval(ra, rb)
    if shared is None:
        return None
    axis, line, lo, hi = shared
    lo, hi = lo + DOOR_MARGIN + width / 2, hi - DOOR_MARGIN - width / 2
    if hi < lo:
        return None
    c = round(float(rng.uniform(lo, hi)), 2)
    x, y = (c, line) if axis == "x" else (line, c)
    return Door(ra.id, rb.id, x, y, width, axis)


def _doors(rng, tree, rooms: list[Room], width: float) -> list[Door]:
    doors: list[Door] = []

    def walk(node):
        if isinstance(node, int):
            return
        walk(node[0]); walk(node[1])
        cands, weights = [], []
        for i in _leaves(node[0]):
            for j in _leaves(node[1]):
                d = _make_door(rng, rooms[i], rooms[j], width)
                if d is not None:
                    ti, tj = rooms[i].room_type, rooms[j].room_type
                    wgt = 3.0 if "living_room" in (ti, tj) else 1.0
                    wgt *= 0.05 if (ti == "bathroom" and tj == "bathroom") else 1.0
                    cands.append(d); weights.append(wgt)
        if not cands:
            raise _Retry
        doors.append(cands[rng.choice(len(cands), p=np.asarray(weights) / sum(weights))])

    walk(tree)
    linked = {frozenset((d.room_a, d.room_b)) for d in doors}
    for i in range(len(rooms)):
        for j in range(i + 1, len(rooms)):
            if frozenset((i, j)) in linked or "bathroom" in (rooms[i].room_type, rooms[j].room_type):
                continue
            if rng.random() < 0.25:
                d = _make_door(rng, rooms[i], rooms[j], width)
                if d is not None:
                    doors.append(d)
    return doors


def _walls(room: Room, doors: list[Door], height: float) -> list[Wall]:
    t = WALL_THICKNESS
    walls = []
    edges = [  # (axis the wall runs along, line, lo, hi, strip box builder)
        ("x", room.y0, room.x0, room.x1, lambda a, b: (a, room.y0, b, room.y0 + t)),
        ("x", room.y1, room.x0, room.x1, lambda a, b: (a, room.y1 - t, b, room.y1)),
        ("y", room.x0, room.y0, room.y1, lambda a, b: (room.x0, a, room.x0 + t, b)),
        ("y", room.x1, room.y0, room.y1, lambda a, b: (room.x1 - t, a, room.x1, b)),
    ]
    for axis, line, lo, hi, box in edges:
        cuts = []
        for d in doors:
            if room.id not in (d.room_a, d.room_b) or d.axis != axis:
                continue
            dl, dc = (d.y, d.x) if axis == "x" else (d.x, d.y)
            if abs(dl - line) < 1e-6 and lo < dc < hi:
                cuts.append((dc - d.width / 2, dc + d.width / 2))
        pos = lo
        for a, b in sorted(cuts):
            if a > pos:
                walls.append(Wall(room.id, *box(pos, a), 0.0, height, room.wall_color))
            walls.append(Wall(room.id, *box(a, b), DOOR_HEIGHT, height, room.wall_color))  # lintel
            pos = b
        if hi > pos:
            walls.append(Wall(room.id, *box(pos, hi), 0.0, height, room.wall_color))
    return walls


# ---------------------------------------------------------------------------------------- objects
def _footprint(size, yaw):
    sx, sy, sz = size
    return (sy, sx, sz) if abs(math.sin(yaw)) > 0.5 else (sx, sy, sz)


class _Placer:
    """Keeps the footprints placed so far and the door clearance zones."""

    def __init__(self, doors: list[Door]):
        self.boxes: list[tuple[float, float, float, float]] = []
        self.keepout = []
        for d in doors:
            r = d.width / 2 + 0.1
            self.keepout.append((d.x - r - (0.55 if d.axis == "y" else 0), d.y - r - (0.55 if d.axis == "x" else 0),
                                 d.x + r + (0.55 if d.axis == "y" else 0), d.y + r + (0.55 if d.axis == "x" else 0)))

    def free(self, box, margin=0.05) -> bool:
        x0, y0, x1, y1 = box
        for b in self.boxes + self.keepout:
            if x0 < b[2] + margin and b[0] - margin < x1 and y0 < b[3] + margin and b[1] - margin < y1:
                return False
        return True


def _color(rng, category) -> tuple[float, float, float]:
    fam = CATEGORIES[category].colors
    base = np.asarray(fam[rng.integers(len(fam))])
    return tuple(float(v) for v in np.clip(base + rng.normal(0, 0.04, 3), 0, 1).round(3))


def _scaled_size(rng, category):
    s = np.asarray(CATEGORIES[category].size) * rng.uniform(0.9, 1.1)
    if category == "Counter":
        s[0] = CATEGORIES[category].size[0] * rng.uniform(0.7, 1.5)
    return tuple(float(v) for v in s.round(3))


def _place_furniture(rng, room: Room, category: str, placer: _Placer, objects, near=None) -> ObjectInstance | None:
    spec = CATEGORIES[category]
    size = _scaled_size(rng, category)
    t = WALL_THICKNESS + 0.02
    for _ in range(30):
        if near is not None:  # a chair beside its table or desk
            lo, hi = near.bbox_min, near.bbox_max
            side = rng.integers(4)
            yaw = [math.pi / 2, -math.pi / 2, math.pi, 0.0][side]  # back away from the table
            fx, fy, _ = _footprint(size, yaw)
            cx = [lo[0] - fx / 2 - 0.05, hi[0] + fx / 2 + 0.05, rng.uniform(lo[0], hi[0]), rng.uniform(lo[0], hi[0])][side]
            cy = [rng.uniform(lo[1], hi[1]), rng.uniform(lo[1], hi[1]), lo[1] - fy / 2 - 0.05, hi[1] + fy / 2 + 0.05][side]
        elif spec.against_wall:
            side = rng.integers(4)  # 0: south wall, 1: north, 2: west, 3: east; the back (+y local) to the wall
            yaw = [math.pi, 0.0, math.pi / 2, -math.pi / 2][side]
            fx, fy, _ = _footprint(size, yaw)
            if side < 2:
                cx = rng.uniform(room.x0 + t + fx / 2, max(room.x1 - t - fx / 2, room.x0 + t + fx / 2))
                cy = room.y0 + t + fy / 2 if side == 0 else room.y1 - t - fy / 2
            else:
                cy = rng.uniform(room.y0 + t + fy / 2, max(room.y1 - t - fy / 2, room.y0 + t + fy / 2))
                cx = room.x0 + t + fx / 2 if side == 2 else room.x1 - t - fx / 2
        else:
            yaw = float(rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]))
            fx, fy, _ = _footprint(size, yaw)
            m = 0.6
            if room.x1 - room.x0 < fx + 2 * m or room.y1 - room.y0 < fy + 2 * m:
                return None
            cx = rng.uniform(room.x0 + m + fx / 2, room.x1 - m - fx / 2)
            cy = rng.uniform(room.y0 + m + fy / 2, room.y1 - m - fy / 2)
        box = (cx - fx / 2, cy - fy / 2, cx + fx / 2, cy + fy / 2)
        inside = box[0] >= room.x0 + t - 1e-6 and box[2] <= room.x1 - t + 1e-6 and box[1] >= room.y0 + t - 1e-6 and box[3] <= room.y1 - t + 1e-6
        if inside and placer.free(box):
            placer.boxes.append(box)
            obj = ObjectInstance(len(objects), category, room.id, (round(cx, 3), round(cy, 3), 0.0), yaw,
                                 _footprint(size, yaw), _color(rng, category))
            objects.append(obj)
            return obj
    return None


def _place_small(rng, room: Room, category: str, placer: _Placer, objects, surfaces) -> ObjectInstance | None:
    spec = CATEGORIES[category]
    size = _scaled_size(rng, category)
    on_floor_p = {"BasketBall": 0.6, "BaseballBat": 0.5, "GarbageCan": 1.0}.get(category, 0.15)
    if spec.placement == "on_stand":
        stands = [o for o in surfaces if o.category == "TVStand" and o.room_id == room.id]
        candidates, on_floor_p = stands, 0.0
    else:
        candidates = [o for o in surfaces if o.room_id == room.id]
    if candidates and rng.random() >= on_floor_p:
        for _ in range(15):
            parent = candidates[rng.integers(len(candidates))]
            yaw = parent.yaw if category == "Television" else float(rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]))
            fx, fy, fz = _footprint(size, yaw)
            lo, hi = parent.bbox_min, parent.bbox_max
            if hi[0] - lo[0] < fx + 0.04 or hi[1] - lo[1] < fy + 0.04:
                continue
            cx = rng.uniform(lo[0] + fx / 2 + 0.02, hi[0] - fx / 2 - 0.02)
            cy = rng.uniform(lo[1] + fy / 2 + 0.02, hi[1] - fy / 2 - 0.02)
            if category == "Television":
                cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
            box = (cx - fx / 2, cy - fy / 2, cx + fx / 2, cy + fy / 2)
            clash = any(o.parent == parent.id and box[0] < o.bbox_max[0] and o.bbox_min[0] < box[2]
                        and box[1] < o.bbox_max[1] and o.bbox_min[1] < box[3] for o in objects)
            if clash:
                continue
            obj = ObjectInstance(len(objects), category, room.id, (round(cx, 3), round(cy, 3), round(float(hi[2]), 3)),
                                 yaw, (fx, fy, fz), _color(rng, category), parent=parent.id)
            objects.append(obj)
            return obj
        return None
    if spec.placement == "on_stand":
        return None
    return _place_furniture(rng, room, category, placer, objects) if spec.against_wall or category == "GarbageCan" \
        else _place_free_floor(rng, room, category, size, placer, objects)


def _place_free_floor(rng, room, category, size, placer, objects):
    t = WALL_THICKNESS + 0.03
    for _ in range(30):
        yaw = float(rng.choice([0.0, math.pi / 2]))
        fx, fy, _ = _footprint(size, yaw)
        if room.x1 - room.x0 < fx + 2 * t or room.y1 - room.y0 < fy + 2 * t:
            return None
        # small floor objects lie near the walls, where they do not cut the room in two
        side = rng.integers(4)
        cx = rng.uniform(room.x0 + t + fx / 2, room.x1 - t - fx / 2)
        cy = rng.uniform(room.y0 + t + fy / 2, room.y1 - t - fy / 2)
        if side == 0: cy = room.y0 + t + fy / 2
        elif side == 1: cy = room.y1 - t - fy / 2
        elif side == 2: cx = room.x0 + t + fx / 2
        else: cx = room.x1 - t - fx / 2
        box = (cx - fx / 2, cy - fy / 2, cx + fx / 2, cy + fy / 2)
        if placer.free(box):
            placer.boxes.append(box)
            obj = ObjectInstance(len(objects), category, room.id, (round(cx, 3), round(cy, 3), 0.0), yaw, (fx, fy, size[2]),
                                 _color(rng, category))
            objects.append(obj)
            return obj
    return None


# ---------------------------------------------------------------------------------------- main
def _generate(rng, seed: int, p: HousePreset, n: int) -> House:
    types = _room_types(rng, n)
    specs = [(t, float(rng.uniform(*ROOM_AREA[t]))) for t in types]
    total = sum(a for _, a in specs)
    aspect = float(rng.uniform(0.7, 1.45))
    width = max(_snap(math.sqrt(total * aspect)), 2.5)
    depth = max(_snap(total / width), 2.5)
    leaves: list = []
    tree = _partition(rng, (0.0, 0.0, width, depth), specs, leaves)
    rooms = []
    for i, (t, (x0, y0, x1, y1)) in enumerate(leaves):
        floor = FLOOR_COLORS[t][rng.integers(len(FLOOR_COLORS[t]))]
        wall = WALL_COLORS[rng.integers(len(WALL_COLORS))]
        rooms.append(Room(i, t, x0, y0, x1, y1, tuple(floor), tuple(wall)))
    doors = _doors(rng, tree, rooms, p.door_width)
    walls = [w for r in rooms for w in _walls(r, doors, p.wall_height)]

    placer = _Placer(doors)
    objects: list[ObjectInstance] = []
    targets = set(p.target_categories)
    for room in rooms:
        tables = {}
        for cat, prob, (lo, hi) in ROOM_FURNITURE[room.room_type]:
            if rng.random() >= prob:
                continue
            for _ in range(int(rng.integers(lo, hi + 1))):
                near = None
                if cat == "Chair":
                    near = tables.get("DiningTable") or tables.get("Desk")
                o = _place_furniture(rng, room, cat, placer, objects, near=near)
                if o is not None and cat in ("DiningTable", "Desk"):
                    tables[cat] = o
    surfaces = [o for o in objects if CATEGORIES[o.category].receptacle]
    small_cats = [c for c, s in CATEGORIES.items() if s.placement in ("surface", "on_stand") and c in targets]
    for room in rooms:
        listed = {c: (prob, rng_range) for c, prob, rng_range in ROOM_SMALL_OBJECTS[room.room_type]}
        for cat in small_cats:
            prob, (lo, hi) = listed.get(cat, (OTHER_ROOM_PROBABILITY, (1, 1)))
            if rng.random() >= prob:
                continue
            for _ in range(int(rng.integers(lo, hi + 1))):
                _place_small(rng, room, cat, placer, objects, surfaces)

    house = House(seed, p.name, width, depth, rooms, walls, doors, objects, list(p.target_categories),
                  wall_height=p.wall_height, grid_resolution=p.grid_resolution, agent_radius=p.agent_radius,
                  lights=[{"type": "point", "position": [(r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, p.wall_height - 0.2],
                           "color": [0.9, 0.88, 0.82]} for r in rooms])
    _keep_doors_passable(house)
    _drop_unreachable_targets(house)
    if not house.targets():
        raise _Retry
    return house


def _keep_doors_passable(house: House) -> None:
    """Remove the latest floor objects until every door (and every room) is reachable."""
    for _ in range(len(house.objects) + 1):
        grid = house.grid
        blocked = [d for d in house.doors if not grid.is_reachable(np.array([d.x, d.y]))]
        empty = [r for r in house.rooms if not _room_reachable(grid, r)]
        if not blocked and not empty:
            return
        rooms = {i for d in blocked for i in (d.room_a, d.room_b)} | {r.id for r in empty}
        floor_objs = [o for o in house.objects if o.parent < 0 and o.room_id in rooms]
        if not floor_objs:
            raise _Retry
        _remove_objects(house, {floor_objs[-1].id})
    raise _Retry


def _room_reachable(grid, room: Room) -> bool:
    r0, r1 = int(room.y0 / grid.resolution), int(room.y1 / grid.resolution)
    c0, c1 = int(room.x0 / grid.resolution), int(room.x1 / grid.resolution)
    return bool(grid.reachable[r0:r1, c0:c1].any())


def visible_goal_cells(house: House, obj: ObjectInstance, radius: float = SUCCESS_DISTANCE) -> np.ndarray:
    """Reachable cells within ``radius`` of ``obj`` from which the camera has a line of sight to it."""
    grid = house.grid
    lo, hi = obj.bbox_min, obj.bbox_max
    near = grid.cells_near_box(lo, hi, radius)
    cells = np.argwhere(near)
    ignore = np.zeros(grid.shape, bool)
    boxes = [(lo, hi)]
    if obj.parent >= 0:
        par = house.objects[_index_of(house, obj.parent)]
        boxes.append((par.bbox_min, par.bbox_max))
    res = grid.resolution
    for blo, bhi in boxes:
        r0, r1 = max(int(blo[1] / res) - 1, 0), int(bhi[1] / res) + 2
        c0, c1 = max(int(blo[0] / res) - 1, 0), int(bhi[0] / res) + 2
        ignore[r0:r1, c0:c1] = True
    centre = (lo + hi) / 2
    vis = np.zeros(len(cells), bool)
    for z in (hi[2] - 0.01, centre[2]):
        vis |= grid.line_of_sight(cells, np.array([centre[0], centre[1], z]), ignore)
    out = np.zeros(grid.shape, bool)
    out[cells[vis, 0], cells[vis, 1]] = True
    return out


def _index_of(house: House, obj_id: int) -> int:
    for i, o in enumerate(house.objects):
        if o.id == obj_id:
            return i
    raise KeyError(obj_id)


def _drop_unreachable_targets(house: House) -> None:
    drop = {o.id for o in house.targets() if not visible_goal_cells(house, o).any()}
    if drop:
        _remove_objects(house, drop)


def _remove_objects(house: House, ids: set[int]) -> None:
    """Remove objects (and what stood on them), renumber ids, and invalidate the grid."""
    ids = set(ids)
    ids |= {o.id for o in house.objects if o.parent in ids}
    keep = [o for o in house.objects if o.id not in ids]
    remap = {o.id: i for i, o in enumerate(keep)}
    for o in keep:
        o.id, o.parent = remap[o.id], (remap[o.parent] if o.parent >= 0 else -1)
    house.objects = keep
    house.__dict__.pop("grid", None)
