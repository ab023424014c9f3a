"""Per-env house data stacked into padded tensors, so every per-step quantity is one batched op.

Built once per (re)configuration: the reachable raster, the object table (boxes, categories), the
segmentation-id -> object-slot lookup. Distance fields are added per episode (they depend on the
target), from a cache keyed by house and goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pbrl.envs.houses.generator import visible_goal_cells
from pbrl.envs.houses.house import House


@dataclass
class HouseTensors:
    resolution: float
    reachable: torch.Tensor  # bool [N, H, W]
    extent: torch.Tensor  # long [N, 2]: (rows, cols) of each house's grid
    obj_lo: torch.Tensor  # float [N, O, 3]
    obj_hi: torch.Tensor  # float [N, O, 3]
    obj_category: torch.Tensor  # long [N, O]: index into the preset's target categories, -1 for furniture
    obj_valid: torch.Tensor  # bool [N, O]
    seg_to_slot: torch.Tensor  # long [N, L]: segmentation id -> object slot, -1 for everything else

    @classmethod
    def build(cls, houses: list[House], object_actors: list[list], target_categories: list[str], device) -> "HouseTensors":
        n = len(houses)
        res = houses[0].grid_resolution
        h = max(x.grid.shape[0] for x in houses)
        w = max(x.grid.shape[1] for x in houses)
        o = max(max(len(x.objects) for x in houses), 1)
        reach = np.zeros((n, h, w), bool)
        lo = np.zeros((n, o, 3), np.float32)
        hi = np.zeros((n, o, 3), np.float32)
        cat = -np.ones((n, o), np.int64)
        valid = np.zeros((n, o), bool)
        ids = [[int(a.per_scene_id[0]) for a in actors] for actors in object_actors]
        lut_len = max([max(i, default=0) for i in ids] + [0]) + 1
        lut = -np.ones((n, lut_len), np.int64)
        extent = np.zeros((n, 2), np.int64)
        index = {c: k for k, c in enumerate(target_categories)}
        for i, house in enumerate(houses):
            g = house.grid
            reach[i, : g.shape[0], : g.shape[1]] = g.reachable
            extent[i] = g.shape
            for k, ob in enumerate(house.objects):
                lo[i, k], hi[i, k] = ob.bbox_min, ob.bbox_max
                cat[i, k] = index.get(ob.category, -1)
                valid[i, k] = True
                lut[i, ids[i][k]] = k
        t = lambda a: torch.as_tensor(a, device=device)  # noqa: E731
        return cls(res, t(reach), t(extent), t(lo), t(hi), t(cat), t(valid), t(lut))

    # ------------------------------------------------------------------ lookups
    def cell(self, xy: torch.Tensor) -> torch.Tensor:
        """[N, ..., 2] world xy -> [N, ..., 2] (row, col), unclipped."""
        return torch.stack([torch.floor(xy[..., 1] / self.resolution), torch.floor(xy[..., 0] / self.resolution)], -1).long()

    def lookup(self, raster: torch.Tensor, xy: torch.Tensor, outside) -> torch.Tensor:
        """Sample a per-env raster [N, H, W] at points xy [N, P, 2]; ``outside`` beyond the house."""
        rc = self.cell(xy)
        n, p = xy.shape[:2]
        ext = self.extent[:, None, :]
        inside = (rc >= 0).all(-1) & (rc[..., 0] < ext[..., 0]) & (rc[..., 1] < ext[..., 1])
        r = rc[..., 0].clamp(0, raster.shape[1] - 1)
        c = rc[..., 1].clamp(0, raster.shape[2] - 1)
        env = torch.arange(n, device=xy.device)[:, None].expand(n, p)
        vals = raster[env, r, c]
        return torch.where(inside, vals, torch.as_tensor(outside, dtype=raster.dtype, device=raster.device))

    def box_distance(self, xy: torch.Tensor) -> torch.Tensor:
        """2-D distance [N, O] from each env's agent position xy [N, 2] to each object footprint."""
        p = xy[:, None, :]
        d = torch.clamp(torch.maximum(self.obj_lo[..., :2] - p, p - self.obj_hi[..., :2]), min=0)
        return torch.linalg.norm(d, dim=-1)


class DistanceFieldCache:
    """Geodesic distance fields per (house, goal), computed once with the house's grid."""

    def __init__(self, max_items: int = 256):
        self._cache: dict = {}
        self.max_items = max_items

    def _put(self, key, value):
        if len(self._cache) >= self.max_items:
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = value
        return value

    def to_category(self, house: House, category: str, success_distance: float) -> np.ndarray:
        key = (house.preset, house.seed, id(house), "cat", category, success_distance)
        if key not in self._cache:
            src = np.zeros(house.grid.shape, bool)
            for ob in house.targets(category):
                src |= visible_goal_cells(house, ob, success_distance)
            self._put(key, house.grid.distance_field(src))
        return self._cache[key]

    def to_point(self, house: House, xy) -> np.ndarray:
        rc = tuple(int(v) for v in house.grid.world_to_cell(np.asarray(xy)))
        key = (house.preset, house.seed, id(house), "pt", rc)
        if key not in self._cache:
            src = np.zeros(house.grid.shape, bool)
            src[rc] = True
            self._put(key, house.grid.distance_field(src))
        return self._cache[key]
