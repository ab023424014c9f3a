"""Per-env house data stacked into padded tensors, so every per-step quantity is one batched op.

One slot per env. A slot is (re)written when that env changes house (``set_house``), so envs change
houses independently; the padded size grows when a larger house arrives (``grown`` tells the owner
to re-pad its own rasters). Holds the reachable raster, the obstacle height map (for geometric line
of sight), the object table (boxes, categories, receptacles) and, for the SAPIEN backend, the
segmentation-id -> object-slot lookup, and each object's drawn parts (a chair is its seat, back and
legs) for geometric visibility. Distance fields are per episode (they depend on the target),
from a cache keyed by house and goal.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import torch

from pbrl.envs.houses.generator import visible_goal_cells
from pbrl.envs.houses.house import House


def pad_to(t: torch.Tensor, shape: tuple[int, ...], fill) -> torch.Tensor:
    """``t`` zero-copy when already ``shape``, else a larger tensor with ``t`` in its leading corner."""
    if tuple(t.shape) == tuple(shape):
        return t
    out = torch.full(shape, fill, dtype=t.dtype, device=t.device)
    out[tuple(slice(0, s) for s in t.shape)] = t
    return out


@dataclass
class HouseTensors:
    resolution: float
    reachable: torch.Tensor  # bool [N, H, W]
    heights: torch.Tensor  # float [N, H, W]: top of the tallest wall/obstacle over each cell (0 = floor)
    extent: torch.Tensor  # long [N, 2]: (rows, cols) of each house's grid
    obj_lo: torch.Tensor  # float [N, O, 3]
    obj_hi: torch.Tensor  # float [N, O, 3]
    obj_category: torch.Tensor  # long [N, O]: index into the preset's target categories, -1 for furniture
    obj_parent: torch.Tensor  # long [N, O]: slot of the receptacle an object stands on, -1 on the floor
    obj_valid: torch.Tensor  # bool [N, O]
    seg_to_slot: torch.Tensor  # long [N, L]: segmentation id -> object slot, -1 for everything else
    obj_part_lo: torch.Tensor  # float [N, O, P, 3]: boxes of the primitives each object is drawn with
    obj_part_hi: torch.Tensor  # float [N, O, P, 3]
    obj_part_valid: torch.Tensor  # bool [N, O, P]
    target_categories: tuple[str, ...] = ()
    round_extent: float = 1.0  # object_visual_parts' round sections (visibility.ROUND_PART_EXTENTS)
    generation: int = 0  # bumped by every set_house: what the rules cache per pose is keyed on it
    _derived: dict = field(default_factory=dict, repr=False)  # per_house(): emptied by every set_house
    _last_cell: dict = field(default_factory=dict, repr=False)  # (h, w) -> tensor [h - 1, w - 1]
    _parts: dict = field(default_factory=dict, repr=False)  # id(house) -> (weakref, object_visual_parts(house))
    PARTS_CACHE: ClassVar[int] = 1024  # houses whose parts are kept (a training pool is 200)

    @classmethod
    def empty(cls, n: int, resolution: float, target_categories, device) -> HouseTensors:
        z = lambda *s, dtype=torch.float32, fill=0: torch.full(s, fill, dtype=dtype, device=device)  # noqa: E731
        return cls(
            resolution,
            z(n, 1, 1, dtype=torch.bool),
            z(n, 1, 1),
            z(n, 2, dtype=torch.long),
            z(n, 1, 3),
            z(n, 1, 3),
            z(n, 1, dtype=torch.long, fill=-1),
            z(n, 1, dtype=torch.long, fill=-1),
            z(n, 1, dtype=torch.bool),
            z(n, 1, dtype=torch.long, fill=-1),
            z(n, 1, 1, 3),
            z(n, 1, 1, 3),
            z(n, 1, 1, dtype=torch.bool),
            tuple(target_categories),
        )

    @classmethod
    def build(
        cls, houses: list[House], object_actors: list[list] | None, target_categories: list[str], device
    ) -> HouseTensors:
        """All slots at once (the SAPIEN backend: its envs change house together)."""
        ht = cls.empty(len(houses), houses[0].grid_resolution, target_categories, device)
        for i, house in enumerate(houses):
            ht.set_house(
                i, house, None if object_actors is None else [int(a.per_scene_id[0]) for a in object_actors[i]]
            )
        return ht

    @property
    def num_envs(self) -> int:
        return self.reachable.shape[0]

    def set_house(self, i: int, house: House, seg_ids: list[int] | None = None) -> bool:
        """Write ``house`` into slot ``i``; returns True when the padded raster size grew."""
        if house.grid_resolution != self.resolution:
            raise ValueError(
                f"house {house.preset}/{house.seed} has grid resolution {house.grid_resolution}, "
                f"the env's others {self.resolution}"
            )
        self.generation += 1
        self._derived.clear()
        g = house.grid
        h, w = g.shape
        o = max(len(house.objects), 1)
        n = self.num_envs
        H, W = max(h, self.reachable.shape[1]), max(w, self.reachable.shape[2])
        grown = (H, W) != tuple(self.reachable.shape[1:])
        self.reachable, self.heights = pad_to(self.reachable, (n, H, W), False), pad_to(self.heights, (n, H, W), 0.0)
        M = max(o, self.obj_valid.shape[1])
        self.obj_lo, self.obj_hi = pad_to(self.obj_lo, (n, M, 3), 0.0), pad_to(self.obj_hi, (n, M, 3), 0.0)
        self.obj_category, self.obj_parent = pad_to(self.obj_category, (n, M), -1), pad_to(self.obj_parent, (n, M), -1)
        self.obj_valid = pad_to(self.obj_valid, (n, M), False)
        dev = self.reachable.device
        self.reachable[i] = False
        self.reachable[i, :h, :w] = torch.as_tensor(g.reachable, device=dev)
        self.heights[i] = 0.0
        self.heights[i, :h, :w] = torch.as_tensor(g.heights, device=dev)
        self.extent[i] = torch.tensor([h, w], device=dev)
        index = {c: k for k, c in enumerate(self.target_categories)}
        slot_of = {ob.id: k for k, ob in enumerate(house.objects)}
        k = len(house.objects)
        lo = np.zeros((M, 3), np.float32)
        hi = np.zeros((M, 3), np.float32)
        cat = -np.ones(M, np.int64)
        parent = -np.ones(M, np.int64)
        for j, ob in enumerate(house.objects):
            lo[j], hi[j] = ob.bbox_min, ob.bbox_max
            cat[j] = index.get(ob.category, -1)
            parent[j] = slot_of.get(ob.parent, -1)
        self.obj_lo[i], self.obj_hi[i] = torch.as_tensor(lo, device=dev), torch.as_tensor(hi, device=dev)
        self.obj_category[i], self.obj_parent[i] = torch.as_tensor(cat, device=dev), torch.as_tensor(parent, device=dev)
        self.obj_valid[i] = False
        self.obj_valid[i, :k] = True
        from pbrl.envs.tasks.visibility import object_visual_parts

        cached = self._parts.get(id(house))
        if cached is None or cached[0]() is not house:  # a pure function of the house: once per house
            parts = object_visual_parts(house, round_extent=self.round_extent)
            cached = self._parts[id(house)] = (weakref.ref(house), parts)
            if len(self._parts) > self.PARTS_CACHE:
                self._parts.pop(next(iter(self._parts)))
        plo, phi, pvalid = cached[1]
        P = max(plo.shape[1], self.obj_part_valid.shape[2])
        self.obj_part_lo = pad_to(self.obj_part_lo, (n, M, P, 3), 0.0)
        self.obj_part_hi = pad_to(self.obj_part_hi, (n, M, P, 3), 0.0)
        self.obj_part_valid = pad_to(self.obj_part_valid, (n, M, P), False)
        self.obj_part_valid[i] = False
        p = plo.shape[1]
        self.obj_part_lo[i, :k, :p] = torch.as_tensor(plo, device=dev)
        self.obj_part_hi[i, :k, :p] = torch.as_tensor(phi, device=dev)
        self.obj_part_valid[i, :k, :p] = torch.as_tensor(pvalid, device=dev)
        if seg_ids is not None:
            L = max(max(seg_ids, default=0) + 1, self.seg_to_slot.shape[1])
            self.seg_to_slot = pad_to(self.seg_to_slot, (n, L), -1)
            self.seg_to_slot[i] = -1
            if seg_ids:
                self.seg_to_slot[i, torch.as_tensor(seg_ids, device=dev)] = torch.arange(k, device=dev)
        return grown

    @property
    def is_target(self) -> torch.Tensor:
        """bool [N, O]: target-category instances."""
        return self.obj_valid & (self.obj_category >= 0)

    # ------------------------------------------------------------------ lookups
    def flat_index(
        self, xy: torch.Tensor, h: int, w: int, envs: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Points xy [N, P, 2] -> (index into a flattened [N, h*w] raster, clamped; bool 'inside the
        house') [N, P]. Cell (row, col) = floor((y, x) / resolution); few ops, as it runs every step.
        ``envs`` (long [k]): the points are those envs' ([k, P, 2])."""
        rc = torch.floor(xy.flip(-1) / self.resolution).long()  # (row, col) = (y, x) / resolution
        extent = self.extent if envs is None else self.extent[envs]
        inside = ((rc >= 0) & (rc < extent[:, None, :])).all(-1)
        last = self._last_cell.get((h, w))
        if last is None:
            last = self._last_cell[h, w] = torch.tensor([h - 1, w - 1], device=rc.device)
        rc = torch.minimum(rc.clamp(min=0), last)
        return rc[..., 0] * w + rc[..., 1], inside

    def lookup(self, raster: torch.Tensor, xy: torch.Tensor, outside, envs: torch.Tensor | None = None) -> torch.Tensor:
        """Sample a per-env raster [N, H, W] at points xy [N, P, 2]; ``outside`` beyond the house.
        ``envs`` (long [k]): the points are those envs' ([k, P, 2]) and so is the result."""
        n, h, w = raster.shape
        flat, inside = self.flat_index(xy, h, w, envs)
        return self.gather_flat(raster, flat, inside, outside, envs)

    @staticmethod
    def gather_flat(
        raster: torch.Tensor, flat: torch.Tensor, inside: torch.Tensor, outside, envs: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``raster`` [N, H, W] at the flat indices [N, P] of ``flat_index``; ``outside`` where not inside."""
        n = raster.shape[0]
        if envs is None:
            vals = raster.reshape(n, -1).gather(1, flat.reshape(n, -1)).reshape(inside.shape)
        else:
            hw = raster.shape[1] * raster.shape[2]
            vals = raster.reshape(-1)[flat + (envs * hw).reshape((-1,) + (1,) * (flat.dim() - 1))]
        return torch.where(inside, vals, outside)

    def per_house(self, key: str, compute):
        """``compute()``, a quantity of the houses' tensors alone, computed once until the next ``set_house``."""
        if key not in self._derived:
            self._derived[key] = compute()
        return self._derived[key]

    def centres(self) -> torch.Tensor:
        """float [N, O, 3]: the object boxes' centres."""
        return self.per_house("centres", lambda: (self.obj_lo + self.obj_hi) / 2)

    def box_distance(self, xy: torch.Tensor) -> torch.Tensor:
        """2-D distance [N, O] from each env's agent position xy [N, 2] to each object footprint."""
        p = xy[:, None, :]
        d = torch.clamp(torch.maximum(self.obj_lo[..., :2] - p, p - self.obj_hi[..., :2]), min=0)
        return torch.linalg.norm(d, dim=-1)


def unreachable_window_counts(reachable: np.ndarray, resolution: float, cfg) -> np.ndarray:
    """int [H, W]: per grid cell, the unreachable points of the safety window centred on the cell's
    centre (``NavigationRules.unreachable_in_window`` there; beyond the house counts as unreachable).
    The window's points are ``safety_cell`` apart, a whole number of grid cells, so the count is a
    strided box sum, and separable."""
    f = int(round(cfg.safety_cell / resolution))
    if abs(f * resolution - cfg.safety_cell) > 1e-6:
        raise ValueError(f"the {cfg.safety_cell} m safety cell is not a multiple of the grid's {resolution} m")
    half = cfg.safety_window // 2
    pad = half * f
    u = np.pad((~reachable).astype(np.int32), pad, constant_values=1)
    h, w = reachable.shape
    rows = sum(u[pad + k * f : pad + k * f + h, :] for k in range(-half, half + 1))
    return sum(rows[:, pad + k * f : pad + k * f + w] for k in range(-half, half + 1))


def safety_penalty_raster(house: House, category: str, cfg) -> np.ndarray:
    """float [H, W]: ObjectNav's safety penalty (``objectives.safety``, positive) of a pose in each grid
    cell while the goal is ``category``: none within ``safety_target_radius`` of its instances."""
    grid = house.grid
    n_un = unreachable_window_counts(grid.reachable, grid.resolution, cfg)
    pen = np.where(n_un > cfg.safety_threshold, cfg.safety_scale * n_un, 0.0)
    for ob in house.targets(category):
        pen[grid.cells_near_box(np.asarray(ob.bbox_min), np.asarray(ob.bbox_max), cfg.safety_target_radius)] = 0.0
    return pen


def safety_key(cfg) -> tuple:
    """The objectives config's entries that the safety penalty depends on (a cache key)."""
    return (cfg.safety_scale, cfg.safety_threshold, cfg.safety_window, cfg.safety_cell, cfg.safety_target_radius)


def safety_cost_field(
    house: House, category: str, goal_cells: np.ndarray, cfg, step_size: float, rotate_deg: float
) -> np.ndarray:
    """float32 [headings, H, W]: per pose (heading index, grid cell), the least sum of safety penalties
    (``objectives.safety``, as a cost ≥ 0) over the steps of a walk from it to ``goal_cells`` (inf where
    none leads there), with ObjectNav's actions: a turn of ``rotate_deg`` pays the penalty where it
    stands, a MoveAhead of ``step_size`` (blocked as in ``NavigationRules.apply_action``, from the
    cell's centre) the penalty of the cell it ends in; none within ``safety_target_radius`` of a
    ``category`` instance. Most of a fast walk's penalty is paid turning in cramped places, so the
    heading matters. A tiny cost per step (1e-6) keeps penalty-free edges in the sparse graph and
    prefers the shorter of equally safe walks."""
    grid = house.grid
    src, dst, _, headings = pose_graph(grid, step_size, rotate_deg)
    pen = safety_penalty_raster(house, category, cfg)
    cells = np.argwhere(grid.reachable)
    pose_pen = np.repeat(pen[cells[:, 0], cells[:, 1]], headings) + 1e-6
    goal = np.repeat(goal_cells[cells[:, 0], cells[:, 1]], headings)
    out = np.full((headings, *grid.shape), np.inf, np.float32)
    if goal.any():
        d = pose_cost_to_go(src, dst, pose_pen[dst], np.flatnonzero(goal), len(pose_pen))
        out[:, cells[:, 0], cells[:, 1]] = d.reshape(len(cells), headings).T
    return out


def pose_cost_to_go(src: np.ndarray, dst: np.ndarray, cost: np.ndarray, goal: np.ndarray, n: int) -> np.ndarray:
    """float [n]: the least summed ``cost`` of the steps (``src`` -> ``dst``, ``pose_graph``) of a walk
    from each of the ``n`` poses to any pose of ``goal`` (indices); inf where none leads there. A
    Dijkstra from the goal poses over the reversed steps."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    return dijkstra(csr_matrix((cost, (dst, src)), shape=(n, n)), directed=True, indices=goal, min_only=True)


def pose_graph(grid, step_size: float, rotate_deg: float):
    """The steps between poses (reachable cell, heading index) as (from, to) pose indices (cell index ·
    headings + heading): both turns, and the MoveAheads that are not blocked, from each cell's centre
    to the cell the step ends in."""
    res, (h, w) = grid.resolution, grid.shape
    headings = int(round(360 / rotate_deg))
    cells = np.argwhere(grid.reachable)
    nc = len(cells)
    idx = -np.ones((h, w), np.int64)
    idx[cells[:, 0], cells[:, 1]] = np.arange(nc)
    centre = np.stack([(cells[:, 1] + 0.5) * res, (cells[:, 0] + 0.5) * res], -1)
    n_samples = max(int(np.ceil(step_size / (res * 0.5))), 2)
    src, dst = [], []
    for k in range(headings):
        pose = np.arange(nc) * headings + k
        for turn in (1, -1):
            src.append(pose)
            dst.append(np.arange(nc) * headings + (k + turn) % headings)
        a = np.radians(k * rotate_deg)
        step = np.array([np.cos(a), np.sin(a)]) * step_size
        free = np.ones(nc, bool)
        for t in np.linspace(0, 1, n_samples + 1)[1:]:
            rc = np.floor((centre + t * step)[:, ::-1] / res).astype(np.int64)
            inside = (rc >= 0).all(-1) & (rc[:, 0] < h) & (rc[:, 1] < w)
            rc = np.minimum(np.maximum(rc, 0), [h - 1, w - 1])
            free &= inside & grid.reachable[rc[:, 0], rc[:, 1]]
        rc = np.minimum(np.maximum(np.floor((centre + step)[:, ::-1] / res).astype(np.int64), 0), [h - 1, w - 1])
        to = idx[rc[:, 0], rc[:, 1]]
        free &= to >= 0
        src.append(pose[free])
        dst.append(to[free] * headings + k)
    return np.concatenate(src), np.concatenate(dst), idx, headings


class DistanceFieldCache:
    """Geodesic distance fields per (house, goal), computed once with the house's grid.

    The fields are shared by every cache of this process (``shared``; the houses themselves are shared
    by ``grid_env.HouseCache``), oldest first out beyond the largest ``max_items`` any cache asked for.
    An entry holds its house, so the ``id(house)`` in its key cannot be reused by another house."""

    shared: dict = {}
    shared_max_items = 0

    def __init__(self, max_items: int = 256):
        self._cache = self.shared
        self.max_items = max_items

    @classmethod
    def export(cls) -> list:
        """The shared fields as (key, house, value), for another process (:meth:`load`)."""
        return [(key, house, value) for key, (house, value) in cls.shared.items()]

    @classmethod
    def load(cls, entries: list) -> None:
        """Add fields exported by another process, keyed by this process's houses (their ``id`` here)."""
        for key, house, value in entries:
            cls.shared[(*key[:2], id(house), *key[3:])] = (house, value)

    def _get(self, key, house):
        entry = self._cache.get(key)
        return None if entry is None or entry[0] is not house else entry[1]

    def _put(self, key, house, value):
        limit = DistanceFieldCache.shared_max_items = max(DistanceFieldCache.shared_max_items, int(self.max_items))
        while len(self._cache) >= limit:
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = (house, value)
        return value

    def to_category_with_starts(self, house: House, category: str, success_distance: float):
        """The field to the cells that see a ``category`` instance within ``success_distance``, and the
        ObjectNav start cells it allows (reachable, not already at the goal; in a room so small that
        every cell sees the goal, every reachable cell)."""
        key = (house.preset, house.seed, id(house), "cat", category, success_distance)
        hit = self._get(key, house)
        if hit is None:
            src = np.zeros(house.grid.shape, bool)
            for ob in house.targets(category):
                src |= visible_goal_cells(house, ob, success_distance)
            field = house.grid.distance_field(src)
            starts = np.argwhere(np.isfinite(field) & (field > 0))
            if len(starts) == 0:
                starts = np.argwhere(np.isfinite(field))
            hit = self._put(key, house, (field, starts))
        return hit

    def to_category_safety_cost(
        self, house: House, category: str, success_distance: float, cfg, step_size: float, rotate_deg: float
    ) -> np.ndarray:
        """float32 [headings, H, W]: per pose, the least safety penalty (raw units, ≥ 0) a walk from it to
        the cells that see a ``category`` instance still pays (``safety_cost_field``); Φ of the safety
        shaping (``objectives.safety_potential``)."""
        key = (house.preset, house.seed, id(house), "safety", category, success_distance, safety_key(cfg))
        key = (*key, step_size, rotate_deg)  # (the first three: as ``load`` re-keys them)
        hit = self._get(key, house)
        if hit is None:
            field, _ = self.to_category_with_starts(house, category, success_distance)
            hit = self._put(key, house, safety_cost_field(house, category, field == 0, cfg, step_size, rotate_deg))
        return hit

    def to_instances(self, house: House, counted: np.ndarray, success_distance: float, cell: float) -> np.ndarray:
        """float32 [len(house.objects), h, w]: per object, the geodesic distance (m) to the cells that see
        it within ``success_distance``, as the minimum over each ``cell``-sized block of the grid (the
        0.25 m exploration raster, h × w); inf for objects not ``counted`` and where unreachable."""
        key = (house.preset, house.seed, id(house), "inst", success_distance, cell, counted.tobytes())
        hit = self._get(key, house)
        if hit is None:
            grid = house.grid
            f = int(round(cell / grid.resolution))
            if abs(f * grid.resolution - cell) > 1e-6:
                raise ValueError(f"the {cell} m cell is not a multiple of the grid's {grid.resolution} m")
            h, w = int(np.ceil(house.depth / cell)), int(np.ceil(house.width / cell))
            out = np.full((len(house.objects), h, w), np.inf, np.float32)
            for j in np.flatnonzero(counted):
                fine = np.full((h * f, w * f), np.inf, np.float32)
                field = grid.distance_field(visible_goal_cells(house, house.objects[j], success_distance))
                fine[: min(field.shape[0], h * f), : min(field.shape[1], w * f)] = field[: h * f, : w * f]
                out[j] = fine.reshape(h, f, w, f).min(axis=(1, 3))
            hit = self._put(key, house, out)
        return hit

    def to_point(self, house: House, xy) -> np.ndarray:
        rc = tuple(int(v) for v in house.grid.world_to_cell(np.asarray(xy)))
        key = (house.preset, house.seed, id(house), "pt", rc)
        hit = self._get(key, house)
        if hit is None:
            src = np.zeros(house.grid.shape, bool)
            src[rc] = True
            hit = self._put(key, house, house.grid.distance_field(src))
        return hit
