"""Seeded procedural house generator, in the spirit of ProcTHOR and at its proportions.

1. Floor plan: room types and target areas are drawn (ProcTHOR-sized: living rooms 30-50 m^2,
   kitchens and bedrooms 18-30, bathrooms 6-10; one room alone is a 50-64 m^2 studio), then the
   footprint rectangle is split recursively (area-balanced binary space partition, the other axis
   or another grouping where a room would come out too narrow or too long) into one rectangle
   per room.
2. Doors (0.9 m): one per split, between two rooms facing each other across the split line (so
   every room is connected), plus extra doors between other neighbours. Living room - kitchen
   follow ProcTHOR's open room connections: no wall (37.5 %), a wide opening (37.5 %) or a door.
3. Walls: each room gets its own wall strips (so walls take the room's colour on its side), with
   the door openings cut out and a lintel above each door (none over a removed wall).
4. Furniture by room type, against walls (outer walls and corners first, flush beside each other)
   with a 0.9 m walkway kept clear in front, or free-standing with a walkway all round, away
   from doors, covering at most FLOOR_SHARE of the room; small objects on receptacle tops or,
   less often, on the floor against a wall.
5. Validation: every door must stay passable; target instances that are not reachable and visible
   from some reachable cell are removed (as the release counts only such instances).

The same (preset, seed) always gives the same house.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from pbrl.envs.houses.categories import (
    CATEGORIES,
    FLOOR_COLORS,
    OTHER_ROOM_PROBABILITY,
    ROOM_CLUTTER,
    ROOM_FURNITURE,
    ROOM_SMALL_OBJECTS,
    WALL_COLORS,
)
from pbrl.envs.houses.house import Door, House, ObjectInstance, Room, Wall
from pbrl.envs.houses.presets import HousePreset, get_preset

WALL_THICKNESS = 0.05  # per room side; a wall between two rooms is twice this
SNAP = 0.25
DOOR_HEIGHT = 2.1
DOOR_MARGIN = 0.25
SUCCESS_DISTANCE = 1.0
# Room areas (m^2) and sides (m), ProcTHOR-like: living rooms large, bathrooms small. A house of one
# room is an open-plan studio (a living room of STUDIO_AREA).
ROOM_AREA = {"living_room": (30.0, 50.0), "kitchen": (18.0, 30.0), "bedroom": (18.0, 30.0), "bathroom": (6.0, 10.0)}
STUDIO_AREA = (50.0, 64.0)
MIN_SIDE = {"living_room": 5.0, "kitchen": 3.5, "bedroom": 4.0, "bathroom": 2.0}
MAX_SIDE = {"living_room": 8.5, "kitchen": 6.5, "bedroom": 6.5, "bathroom": 4.0}
ASPECT = (0.6, 1.67)  # footprint width / depth (the outer wall per m^2 grows only 3 % from 1 to 1.6)
# Living room - kitchen: as ProcTHOR's open room connections, no wall with OPEN_P, a wide opening
# (the shared wall less OPEN_PADDING at each end) with FRAME_P, else an ordinary door.
OPEN_P, FRAME_P, OPEN_PADDING = 0.375, 0.375, 0.35
WALKWAY = 0.9  # clear floor kept in front of every piece against a wall and around free-standing ones
ANCHOR_P = 0.9  # a piece against a wall goes into a corner or flush beside another piece this often
PARTITION_TRIES = 3  # groupings of the rooms tried at each split before the whole plan is drawn again
FLOOR_SHARE = 0.12  # furniture covers at most this share of a room's floor (its first piece always fits)
SINGLE_BED_P = 0.7  # beds: single (2/3 the double's width) or double
OUTER_WALL_WEIGHT = 6.0  # a piece goes against an outer wall this many times as often as against an inner one
EXTRA_DOOR_P = 0.5  # a door between two more neighbours (no bathroom) beyond the connecting ones


class _Retry(Exception):
    """This draw failed a constraint; draw again from the same stream."""


def generate_house(seed: int, preset: str | HousePreset = "procthor", max_attempts: int = 200) -> House:
    """Generate the house of ``seed`` under ``preset`` (deterministic)."""
    p = get_preset(preset) if isinstance(preset, str) else preset
    rng = np.random.default_rng([int(seed), zlib.crc32((p.layout_of or p.name).encode())])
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
        return ["living_room"]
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
        if min(w, h) < MIN_SIDE[t] - 1e-6 or max(w, h) > MAX_SIDE[t] + 1e-6:
            raise _Retry
        out.append((t, rect))
        return len(out) - 1
    start = len(out)
    for _ in range(PARTITION_TRIES):  # another grouping of the rooms when neither cut works
        order = [rooms[i] for i in rng.permutation(len(rooms))]
        areas = np.cumsum([a for _, a in order])
        k = int(np.argmin(np.abs(areas[:-1] - areas[-1] / 2))) + 1
        frac = areas[k - 1] / areas[-1]
        # across the longer side first; when a room would come out too narrow or too long, the other way
        for vertical in (True, False) if (x1 - x0) >= (y1 - y0) else (False, True):
            del out[start:]
            lo, hi = (x0, x1) if vertical else (y0, y1)
            cut = _snap(lo + frac * (hi - lo))
            if k == 1:  # a single room on one side: at least as wide as that room type's minimum
                cut = max(cut, lo + math.ceil(MIN_SIDE[order[0][0]] / SNAP) * SNAP)
            if len(order) - k == 1:
                cut = min(cut, hi - math.ceil(MIN_SIDE[order[-1][0]] / SNAP) * SNAP)
            if vertical:
                a, b, axis, ok = (x0, y0, cut, y1), (cut, y0, x1, y1), "y", x0 < cut < x1
            else:
                a, b, axis, ok = (x0, y0, x1, cut), (x0, cut, x1, y1), "x", y0 < cut < y1
            if not ok:
                continue
            try:
                left = _partition(rng, a, order[:k], out)
                right = _partition(rng, b, order[k:], out)
            except _Retry:
                continue
            return (left, right, axis, cut)
    del out[start:]
    raise _Retry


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
    """A door between two rooms that share a wall; between the living room and the kitchen often an
    open connection instead (no wall, or a wide opening)."""
    shared = _shared_interval(ra, rb)
    if shared is None:
        return None
    axis, line, lo, hi = shared
    if {ra.room_type, rb.room_type} == {"living_room", "kitchen"}:
        u = rng.random()
        if u < OPEN_P + FRAME_P:
            pad = 0.0 if u < OPEN_P else OPEN_PADDING
            if hi - lo - 2 * pad >= 1.5:
                c = round((lo + hi) / 2, 3)
                x, y = (c, line) if axis == "x" else (line, c)
                return Door(ra.id, rb.id, x, y, round(hi - lo - 2 * pad, 3), axis)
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
        walk(node[0])
        walk(node[1])
        cands, weights = [], []
        for i in _leaves(node[0]):
            for j in _leaves(node[1]):
                d = _make_door(rng, rooms[i], rooms[j], width)
                if d is not None:
                    ti, tj = rooms[i].room_type, rooms[j].room_type
                    wgt = 3.0 if "living_room" in (ti, tj) else 1.0
                    wgt *= 0.05 if (ti == "bathroom" and tj == "bathroom") else 1.0
                    cands.append(d)
                    weights.append(wgt)
        if not cands:
            raise _Retry
        doors.append(cands[rng.choice(len(cands), p=np.asarray(weights) / sum(weights))])

    walk(tree)
    linked = {frozenset((d.room_a, d.room_b)) for d in doors}
    for i in range(len(rooms)):
        for j in range(i + 1, len(rooms)):
            if frozenset((i, j)) in linked or "bathroom" in (rooms[i].room_type, rooms[j].room_type):
                continue
            if rng.random() < EXTRA_DOOR_P:
                d = _make_door(rng, rooms[i], rooms[j], width)
                if d is not None:
                    doors.append(d)
    return doors


def _narrow_doors(rooms: list[Room], doors: list[Door], width: float) -> list[Door]:
    """For each door in a wall (not an open connection), a second door of ``width`` as near the far
    corner of the same shared wall as a door may be, when that is at least 1 m beyond the first door:
    a short cut that passes close to the walls, where the safety term fires, beside the door in the
    open. Houses with them have routes where being safe costs time (docs/houses.md)."""
    out = []
    for d in doors:
        shared = _shared_interval(rooms[d.room_a], rooms[d.room_b])
        if shared is None or _open_wall(rooms, d):
            continue
        axis, line, lo, hi = shared
        at = d.x if axis == "x" else d.y
        c = lo + DOOR_MARGIN + width / 2 if at - lo > hi - at else hi - DOOR_MARGIN - width / 2
        if abs(c - at) < (d.width + width) / 2 + 1.0:
            continue
        x, y = (round(c, 3), line) if axis == "x" else (line, round(c, 3))
        out.append(Door(d.room_a, d.room_b, x, y, width, axis))
    return out


def _open_wall(rooms: list[Room], d: Door) -> bool:
    """The opening spans the whole wall the two rooms share (no wall between them, no lintel)."""
    shared = _shared_interval(rooms[d.room_a], rooms[d.room_b])
    return shared is not None and d.width >= shared[3] - shared[2] - 1e-6


def _walls(room: Room, rooms: list[Room], doors: list[Door], height: float) -> list[Wall]:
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
                cuts.append((dc - d.width / 2, dc + d.width / 2, _open_wall(rooms, d)))
        pos = lo
        for a, b, open_wall in sorted(cuts):
            if a > pos:
                walls.append(Wall(room.id, *box(pos, a), 0.0, height, room.wall_color))
            if not open_wall:
                walls.append(Wall(room.id, *box(a, b), DOOR_HEIGHT, height, room.wall_color))  # lintel
            pos = b
        if hi > pos:
            walls.append(Wall(room.id, *box(pos, hi), 0.0, height, room.wall_color))
    return walls


# ---------------------------------------------------------------------------------------- objects
def _footprint(size, yaw):
    sx, sy, sz = size
    return (sy, sx, sz) if abs(math.sin(yaw)) > 0.5 else (sx, sy, sz)


def _overlap(a, b, margin=0.0) -> bool:
    return a[0] < b[2] + margin and b[0] - margin < a[2] and a[1] < b[3] + margin and b[1] - margin < a[3]


class _Placer:
    """Keeps the footprints placed so far, the walkways in front of them and the door clearances.

    A walkway is the WALKWAY-deep strip in front of a piece against a wall (or the ring around a
    free-standing one): no other footprint may enter it, except the piece's own companions (a chair
    at its desk or table, the coffee table before its sofa). Walkways may overlap each other.
    """

    def __init__(self, doors: list[Door], width: float, depth: float):
        self.width, self.depth = width, depth  # of the house: which room sides are outer walls
        self.boxes: list[tuple[float, float, float, float]] = []
        self.walkways: list[tuple[int, tuple[float, float, float, float]]] = []  # (owner box index, zone)
        self.keepout = []
        for d in doors:
            r = d.width / 2 + 0.1
            self.keepout.append(
                (
                    d.x - r - (0.55 if d.axis == "y" else 0),
                    d.y - r - (0.55 if d.axis == "x" else 0),
                    d.x + r + (0.55 if d.axis == "y" else 0),
                    d.y + r + (0.55 if d.axis == "x" else 0),
                )
            )

    def free(self, box, walkway=None, companion_of: int | None = None, margin=0.05) -> bool:
        """``box`` touches no footprint, door clearance or other piece's walkway; its own
        ``walkway`` (if any) holds no footprint."""
        if any(_overlap(box, b, margin) for b in self.boxes + self.keepout):
            return False
        if any(_overlap(box, z) for owner, z in self.walkways if owner != companion_of):
            return False
        return walkway is None or not any(_overlap(z, b) for z in walkway for b in self.boxes)

    def add(self, box, walkway=()) -> int:
        self.boxes.append(box)
        i = len(self.boxes) - 1
        self.walkways += [(i, z) for z in walkway]
        return i


def _color(rng, category) -> tuple[float, float, float]:
    fam = CATEGORIES[category].colors
    base = np.asarray(fam[rng.integers(len(fam))])
    return tuple(float(v) for v in np.clip(base + rng.normal(0, 0.04, 3), 0, 1).round(3))


def _scaled_size(rng, category):
    s = np.asarray(CATEGORIES[category].size) * rng.uniform(0.9, 1.1)
    if category == "Counter":
        s[0] = CATEGORIES[category].size[0] * rng.uniform(0.7, 1.5)
    if category == "Bed" and rng.random() < SINGLE_BED_P:  # a single bed: the double's length, 2/3 its width
        s[0] *= 2 / 3
    return tuple(float(v) for v in s.round(3))


def _area(size) -> float:
    return float(size[0] * size[1])


def _inner(room: Room, pad: float = 0.0):
    """The room's floor inside its wall faces, shrunk by ``pad``."""
    t = WALL_THICKNESS + 0.02
    return room.x0 + t + pad, room.y0 + t + pad, room.x1 - t - pad, room.y1 - t - pad


def _inside(box, bounds) -> bool:
    return (
        box[0] >= bounds[0] - 1e-6
        and box[1] >= bounds[1] - 1e-6
        and box[2] <= bounds[2] + 1e-6
        and box[3] <= bounds[3] + 1e-6
    )


def _along_wall(rng, lo: float, hi: float, length: float, taken: list[tuple[float, float]]) -> float:
    """Centre of a piece of ``length`` on a wall running from ``lo`` to ``hi``: into a corner or flush
    beside a piece already on that wall with probability ANCHOR_P, else anywhere."""
    if rng.random() < ANCHOR_P:
        spots = [lo + length / 2, hi - length / 2]
        for a, b in taken:
            spots += [a - 0.02 - length / 2, b + 0.02 + length / 2]
        return float(spots[rng.integers(len(spots))])
    return float(rng.uniform(lo + length / 2, max(hi - length / 2, lo + length / 2)))


def _wall_piece(rng, room: Room, size, placer: _Placer, walkway: float):
    """(box, yaw, zones) of a piece with its back to a wall and ``walkway`` m of clear floor before it."""
    x0, y0, x1, y1 = _inner(room)
    # 0: south wall, 1: north, 2: west, 3: east; the back (+y local) to the wall. Outer walls first:
    # beyond them nothing is reachable anyway, while a piece on an inner wall narrows both rooms.
    outer = np.array([room.y0 < 1e-6, room.y1 > placer.depth - 1e-6, room.x0 < 1e-6, room.x1 > placer.width - 1e-6])
    weight = np.where(outer, OUTER_WALL_WEIGHT, 1.0)
    side = int(rng.choice(4, p=weight / weight.sum()))
    yaw = [math.pi, 0.0, math.pi / 2, -math.pi / 2][side]
    fx, fy, _ = _footprint(size, yaw)
    if side < 2:
        cy = y0 + fy / 2 if side == 0 else y1 - fy / 2
        taken = [
            (b[0], b[2]) for b in placer.boxes if abs((b[1] if side == 0 else b[3]) - (y0 if side == 0 else y1)) < 0.03
        ]
        cx = _along_wall(rng, x0, x1, fx, taken)
    else:
        cx = x0 + fx / 2 if side == 2 else x1 - fx / 2
        taken = [
            (b[1], b[3]) for b in placer.boxes if abs((b[0] if side == 2 else b[2]) - (x0 if side == 2 else x1)) < 0.03
        ]
        cy = _along_wall(rng, y0, y1, fy, taken)
    box = (cx - fx / 2, cy - fy / 2, cx + fx / 2, cy + fy / 2)
    zone = [
        (box[0], box[3], box[2], box[3] + walkway),
        (box[0], box[1] - walkway, box[2], box[1]),
        (box[2], box[1], box[2] + walkway, box[3]),
        (box[0] - walkway, box[1], box[0], box[3]),
    ][side]
    if walkway and not _inside(zone, (x0, y0, x1, y1)):
        return None  # less than a walkway to the opposite wall
    return box, yaw, ([zone] if walkway else [])


def _ring(box, width: float):
    """The four strips of ``width`` around ``box``: south, north, west, east."""
    x0, y0, x1, y1 = box
    return [
        (x0 - width, y0 - width, x1 + width, y0),
        (x0 - width, y1, x1 + width, y1 + width),
        (x0 - width, y0, x0, y1),
        (x1, y0, x1 + width, y1),
    ]


def _place_furniture(rng, room: Room, category: str, placer: _Placer, objects, near=None):
    """One piece of furniture: against a wall with a walkway before it, or free-standing with a
    walkway all round (tables), or beside ``near`` (a chair at its table or desk, a coffee table
    before the sofa). Returns (object, placer index), or None when it does not fit."""
    spec = CATEGORIES[category]
    size = _scaled_size(rng, category)
    bounds = _inner(room)
    for _ in range(30):
        companion_of = None
        if near is not None:
            obj, idx = near
            lo, hi = obj.bbox_min, obj.bbox_max
            if CATEGORIES[obj.category].against_wall:  # the open side of a wall piece: its front
                side = _front_side(obj.yaw)
            else:
                side = int(rng.integers(4))
            yaw = [math.pi / 2, -math.pi / 2, math.pi, 0.0][side]  # facing the piece it belongs to
            fx, fy, _ = _footprint(size, yaw)
            gap = 0.45 if category == "CoffeeTable" else 0.05
            cx = [lo[0] - fx / 2 - gap, hi[0] + fx / 2 + gap, rng.uniform(lo[0], hi[0]), rng.uniform(lo[0], hi[0])][
                side
            ]
            cy = [rng.uniform(lo[1], hi[1]), rng.uniform(lo[1], hi[1]), lo[1] - fy / 2 - gap, hi[1] + fy / 2 + gap][
                side
            ]
            if category == "CoffeeTable":
                cx, cy = (cx, (lo[1] + hi[1]) / 2) if side < 2 else ((lo[0] + hi[0]) / 2, cy)
            box = (cx - fx / 2, cy - fy / 2, cx + fx / 2, cy + fy / 2)
            zones = (
                [z for k, z in enumerate(_ring(box, WALKWAY)) if k != {0: 3, 1: 2, 2: 1, 3: 0}[side]]
                if category == "CoffeeTable"
                else []
            )
            companion_of = idx
        elif spec.against_wall or category == "Chair":  # a lone chair: an armchair against a wall
            placed = _wall_piece(rng, room, size, placer, WALKWAY + (0.5 if category == "Desk" else 0.0))
            if placed is None:
                continue
            box, yaw, zones = placed
        else:
            yaw = float(rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]))
            fx, fy, _ = _footprint(size, yaw)
            m = WALKWAY + (0.5 if category == "DiningTable" else 0.0)  # chairs go round a dining table
            x0, y0, x1, y1 = _inner(room, m)
            if x1 - x0 < fx or y1 - y0 < fy:
                return None
            cx, cy = rng.uniform(x0 + fx / 2, x1 - fx / 2), rng.uniform(y0 + fy / 2, y1 - fy / 2)
            box = (cx - fx / 2, cy - fy / 2, cx + fx / 2, cy + fy / 2)
            zones = _ring(box, m)
        if not _inside(box, bounds) or any(not _inside(z, bounds) for z in zones):
            continue
        if placer.free(box, zones, companion_of):
            idx = placer.add(box, zones)
            cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
            obj = ObjectInstance(
                len(objects),
                category,
                room.id,
                (round(cx, 3), round(cy, 3), 0.0),
                yaw,
                _footprint(size, yaw),
                _color(rng, category),
            )
            objects.append(obj)
            return obj, idx
    return None


def _front_side(yaw: float) -> int:
    """Side of a wall piece (yaw as in _wall_piece) where its front is, in the companion indexing
    (0: west of it, 1: east, 2: south, 3: north)."""
    s, c = round(math.sin(yaw)), round(math.cos(yaw))
    # yaw pi: back to the south wall, front north (3); 0: back north, front south (2);
    # pi/2: back to the west wall, front east (1); -pi/2: back east, front west (0)
    return {(0, -1): 3, (0, 1): 2, (1, 0): 1, (-1, 0): 0}[(s, c)]


def _place_small(
    rng, room: Room, category: str, placer: _Placer, objects, surfaces, floor: bool = True
) -> ObjectInstance | None:
    spec = CATEGORIES[category]
    size = _scaled_size(rng, category)
    on_floor_p = {"BasketBall": 0.6, "BaseballBat": 0.5, "GarbageCan": 1.0}.get(category, 0.15) if floor else 0.0
    if spec.placement == "on_stand":
        stands = [o for o in surfaces if o.category == "TVStand" and o.room_id == room.id]
        candidates, on_floor_p = stands, 0.0
    else:
        candidates = [o for o in surfaces if o.room_id == room.id]
    if candidates and rng.random() >= on_floor_p:
        for _ in range(15):
            parent = candidates[rng.integers(len(candidates))]
            yaw = (
                parent.yaw if category == "Television" else float(rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]))
            )
            fx, fy, fz = _footprint(size, yaw)
            lo, hi = parent.bbox_min, parent.bbox_max
            if hi[0] - lo[0] < fx + 0.04 or hi[1] - lo[1] < fy + 0.04:
                continue
            cx = rng.uniform(lo[0] + fx / 2 + 0.02, hi[0] - fx / 2 - 0.02)
            cy = rng.uniform(lo[1] + fy / 2 + 0.02, hi[1] - fy / 2 - 0.02)
            if category == "Television":
                cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
            box = (cx - fx / 2, cy - fy / 2, cx + fx / 2, cy + fy / 2)
            clash = any(
                o.parent == parent.id
                and box[0] < o.bbox_max[0]
                and o.bbox_min[0] < box[2]
                and box[1] < o.bbox_max[1]
                and o.bbox_min[1] < box[3]
                for o in objects
            )
            if clash:
                continue
            obj = ObjectInstance(
                len(objects),
                category,
                room.id,
                (round(cx, 3), round(cy, 3), round(float(hi[2]), 3)),
                yaw,
                (fx, fy, fz),
                _color(rng, category),
                parent=parent.id,
            )
            objects.append(obj)
            return obj
        return None
    if spec.placement == "on_stand" or not floor:
        return None
    if category == "GarbageCan" or spec.against_wall:
        placed = _place_furniture(rng, room, category, placer, objects)
        return None if placed is None else placed[0]
    return _place_free_floor(rng, room, category, size, placer, objects)


def _place_free_floor(rng, room, category, size, placer, objects):
    """A small object on the floor: against a wall (corners first), out of walkways and doorways."""
    for _ in range(30):
        placed = _wall_piece(rng, room, size, placer, 0.0)
        if placed is None:
            continue
        box, yaw, _ = placed
        if placer.free(box):
            placer.add(box)
            cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
            obj = ObjectInstance(
                len(objects),
                category,
                room.id,
                (round(cx, 3), round(cy, 3), 0.0),
                yaw,
                _footprint(size, yaw),
                _color(rng, category),
            )
            objects.append(obj)
            return obj
    return None


# ---------------------------------------------------------------------------------------- main
def _generate(rng, seed: int, p: HousePreset, n: int) -> House:
    types = _room_types(rng, n)
    specs = [(t, float(rng.uniform(*(STUDIO_AREA if n == 1 else ROOM_AREA[t])))) for t in types]
    total = sum(a for _, a in specs)
    if p.area is not None and not p.area[0] <= total <= p.area[1]:
        scaled = min(max(total, p.area[0]), p.area[1])
        specs = [(t, a * scaled / total) for t, a in specs]
        total = scaled
    aspect = float(rng.uniform(*ASPECT))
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
    if p.narrow_door_width > 0:
        doors += _narrow_doors(rooms, doors, p.narrow_door_width)
    walls = [w for r in rooms for w in _walls(r, rooms, doors, p.wall_height)]

    placer = _Placer(doors, width, depth)
    objects: list[ObjectInstance] = []
    targets = set(p.target_categories)
    for room in rooms:
        anchors = {}  # pieces that others go beside: (object, placer index)
        covered = 0.0
        for cat, prob, (lo, hi) in ROOM_FURNITURE[room.room_type]:
            if rng.random() >= prob:
                continue
            for _ in range(int(rng.integers(lo, hi + 1))):
                if covered > 0 and covered + _area(CATEGORIES[cat].size) > FLOOR_SHARE * room.area:
                    continue
                near = None
                if cat == "Chair":
                    near = anchors.get("DiningTable") or anchors.get("Desk")
                elif cat == "CoffeeTable":
                    near = anchors.get("Sofa")
                placed = _place_furniture(rng, room, cat, placer, objects, near=near)
                if placed is not None:
                    covered += _area(placed[0].size)
                    if cat in ("DiningTable", "Desk", "Sofa"):
                        anchors[cat] = placed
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
    if p.clutter:  # after everything else: the houses of a preset without clutter are unchanged
        for room in rooms:
            for cat, (lo, hi) in ROOM_CLUTTER[room.room_type]:
                for _ in range(int(rng.integers(lo, hi + 1))):
                    _place_small(rng, room, cat, placer, objects, surfaces, floor=False)

    house = House(
        seed,
        p.name,
        width,
        depth,
        rooms,
        walls,
        doors,
        objects,
        list(p.target_categories),
        wall_height=p.wall_height,
        grid_resolution=p.grid_resolution,
        agent_radius=p.agent_radius,
        lights=[
            {
                "type": "point",
                "position": [(r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, p.wall_height - 0.2],
                "color": [0.9, 0.88, 0.82],
            }
            for r in rooms
        ],
    )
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
    """Reachable cells within ``radius`` of ``obj`` from which the camera has a line of sight to it.

    Read-only; computed once per grid and box (a house's generation, its goal fields and its object
    fields each ask for the same masks, and the line-of-sight tests are most of a house's set-up)."""
    grid = house.grid
    lo, hi = obj.bbox_min, obj.bbox_max
    boxes = [(lo, hi)]
    if obj.parent >= 0:
        par = house.objects[_index_of(house, obj.parent)]
        boxes.append((par.bbox_min, par.bbox_max))
    key = (float(radius), *(np.asarray(b, np.float64).tobytes() for box in boxes for b in box))
    if key not in grid._sight:
        grid._sight[key] = _visible_goal_cells(grid, boxes, radius)
    return grid._sight[key]


def _visible_goal_cells(grid, boxes: list, radius: float) -> np.ndarray:
    lo, hi = boxes[0]
    cells = np.argwhere(grid.cells_near_box(lo, hi, radius))
    ignore = np.zeros(grid.shape, bool)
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
    out.setflags(write=False)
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
