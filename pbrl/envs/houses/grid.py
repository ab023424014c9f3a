"""The navigation grid of a house: occupancy raster, obstacle heights, reachable cells, geodesic
distance fields and a 2.5-D line-of-sight test.

Cell (r, c) covers x in [c*res, (c+1)*res), y in [r*res, (r+1)*res). A cell is *reachable* when the
agent's disk (radius ``agent_radius``) centred on it lies in free space and it belongs to the
largest free region (the one the rooms share). Geodesic distances are shortest paths over
8-connected reachable cells, computed once per house and goal set, so that every per-step quantity
in the env is a tensor lookup.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

CAMERA_HEIGHT = 0.87


@dataclass
class NavigationGrid:
    resolution: float
    occupancy: np.ndarray  # bool [H, W]: an obstacle covers the cell
    heights: np.ndarray  # float32 [H, W]: top of the tallest obstacle over the cell (0 = floor)
    reachable: np.ndarray  # bool [H, W]
    agent_radius: float
    _graph: csr_matrix | None = field(default=None, repr=False)
    _index: np.ndarray | None = field(default=None, repr=False)
    # per-object goal-visibility masks on this grid (``visible_goal_cells``); a changed house builds a new grid
    _sight: dict = field(default_factory=dict, repr=False, compare=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_house(cls, house, resolution: float | None = None) -> NavigationGrid:
        res = resolution or house.grid_resolution
        h, w = int(np.ceil(house.depth / res)), int(np.ceil(house.width / res))
        heights = np.zeros((h, w), np.float32)
        for wall in house.walls:
            if wall.z0 > 0:  # a lintel above a door: the agent passes under it
                continue
            _raise_box(heights, res, wall.x0, wall.y0, wall.x1, wall.y1, wall.z1)
        for obj in house.objects:
            if obj.parent >= 0:  # on a receptacle: not an obstacle of its own
                continue
            lo, hi = obj.bbox_min, obj.bbox_max
            _raise_box(heights, res, lo[0], lo[1], hi[0], hi[1], hi[2])
        occupancy = heights > 0
        reachable = free_space(occupancy, res, house.agent_radius)
        return cls(res, occupancy, heights, reachable, house.agent_radius)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupancy.shape

    # ------------------------------------------------------------------ coordinates
    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """[..., 2] world (x, y) -> [..., 2] integer (row, col); may lie outside the grid."""
        xy = np.asarray(xy, np.float64)
        return np.stack([np.floor(xy[..., 1] / self.resolution), np.floor(xy[..., 0] / self.resolution)], -1).astype(
            np.int64
        )

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        rc = np.asarray(rc, np.float64)
        return np.stack([(rc[..., 1] + 0.5) * self.resolution, (rc[..., 0] + 0.5) * self.resolution], -1)

    def is_reachable(self, xy: np.ndarray) -> np.ndarray:
        rc = self.world_to_cell(xy)
        inside = (rc[..., 0] >= 0) & (rc[..., 0] < self.shape[0]) & (rc[..., 1] >= 0) & (rc[..., 1] < self.shape[1])
        out = np.zeros(rc.shape[:-1], bool)
        out[inside] = self.reachable[rc[inside][:, 0], rc[inside][:, 1]]
        return out

    # ------------------------------------------------------------------ geodesic distance
    def _reachable_graph(self) -> tuple[csr_matrix, np.ndarray]:
        if self._graph is None:
            idx = -np.ones(self.shape, np.int64)
            cells = np.argwhere(self.reachable)
            idx[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
            rows, cols, costs = [], [], []
            h, w = self.shape
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                r2, c2 = cells[:, 0] + dr, cells[:, 1] + dc
                ok = (r2 >= 0) & (r2 < h) & (c2 >= 0) & (c2 < w)
                a = idx[cells[ok, 0], cells[ok, 1]]
                b = idx[r2[ok], c2[ok]]
                if dr and dc:  # a diagonal step must not cut a corner
                    b = np.where((idx[cells[ok, 0] + dr, cells[ok, 1]] >= 0) & (idx[cells[ok, 0], c2[ok]] >= 0), b, -1)
                keep = b >= 0
                rows.append(a[keep])
                cols.append(b[keep])
                costs.append(np.full(keep.sum(), self.resolution * (np.sqrt(2.0) if dr and dc else 1.0)))
            r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(costs)
            n = len(cells)
            self._graph = csr_matrix(
                (np.concatenate([v, v]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n)
            )
            self._index = idx
        return self._graph, self._index

    def distance_field(self, sources: np.ndarray) -> np.ndarray:
        """Geodesic distance (m) from every cell to the nearest source cell; inf where unreachable.

        ``sources`` is a bool [H, W] mask; only its reachable cells count.
        """
        graph, idx = self._reachable_graph()
        src = idx[sources & self.reachable]
        out = np.full(self.shape, np.inf, np.float32)
        if len(src) == 0:
            return out
        d = dijkstra(graph, directed=False, indices=src, min_only=True)
        out[self.reachable] = d[idx[self.reachable]]
        return out

    # ------------------------------------------------------------------ visibility
    def cells_near_box(self, lo: np.ndarray, hi: np.ndarray, radius: float) -> np.ndarray:
        """Reachable cells whose centre lies within ``radius`` (2-D) of the box footprint."""
        h, w = self.shape
        res = self.resolution
        r0, r1 = max(int((lo[1] - radius) / res) - 1, 0), min(int((hi[1] + radius) / res) + 2, h)
        c0, c1 = max(int((lo[0] - radius) / res) - 1, 0), min(int((hi[0] + radius) / res) + 2, w)
        mask = np.zeros(self.shape, bool)
        if r0 >= r1 or c0 >= c1:
            return mask
        rr, cc = np.mgrid[r0:r1, c0:c1]
        x, y = (cc + 0.5) * res, (rr + 0.5) * res
        dx = np.maximum(np.maximum(lo[0] - x, 0), x - hi[0])
        dy = np.maximum(np.maximum(lo[1] - y, 0), y - hi[1])
        mask[r0:r1, c0:c1] = (np.hypot(dx, dy) <= radius) & self.reachable[r0:r1, c0:c1]
        return mask

    def line_of_sight(
        self, cells: np.ndarray, target: np.ndarray, ignore: np.ndarray, eye_height: float = CAMERA_HEIGHT
    ) -> np.ndarray:
        """2.5-D visibility of a 3-D point from the camera above each cell.

        A ray is blocked where an obstacle (wall or furniture, from ``heights``) rises above it;
        cells in the bool mask ``ignore`` (the object itself and what it stands on) never block.
        Returns bool [len(cells)].
        """
        if len(cells) == 0:
            return np.zeros(0, bool)
        eye = np.concatenate([self.cell_to_world(cells), np.full((len(cells), 1), eye_height)], 1)
        delta = np.asarray(target, np.float64)[None] - eye
        length = np.linalg.norm(delta[:, :2], axis=1).max()
        n = max(int(np.ceil(length / (self.resolution * 0.5))), 2)
        t = np.linspace(0.0, 1.0, n)[None, :, None]
        pts = eye[:, None] + t * delta[:, None]  # [C, n, 3]
        rc = self.world_to_cell(pts[..., :2])
        rc[..., 0] = rc[..., 0].clip(0, self.shape[0] - 1)
        rc[..., 1] = rc[..., 1].clip(0, self.shape[1] - 1)
        hgt = self.heights[rc[..., 0], rc[..., 1]]
        blocked = (hgt > pts[..., 2]) & ~ignore[rc[..., 0], rc[..., 1]]
        return ~blocked.any(1)


def free_space(occupancy: np.ndarray, res: float, radius: float) -> np.ndarray:
    """Cells where a disk of ``radius`` fits (the grid border counts as an obstacle), keeping the
    largest 8-connected region only."""
    padded = np.pad(occupancy, 1, constant_values=True)
    clearance = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1] * res
    free = clearance > radius
    labels, n = ndimage.label(free, structure=np.ones((3, 3)))
    if n == 0:
        return free
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def _raise_box(heights: np.ndarray, res: float, x0, y0, x1, y1, top) -> None:
    """Raise ``heights`` to ``top`` over the cells whose centres lie in the box footprint."""
    h, w = heights.shape
    c0, c1 = int(np.ceil(min(x0, x1) / res - 0.5)), int(np.floor(max(x0, x1) / res - 0.5)) + 1
    r0, r1 = int(np.ceil(min(y0, y1) / res - 0.5)), int(np.floor(max(y0, y1) / res - 0.5)) + 1
    if c1 <= c0:  # thinner than a cell: cover the cell under its centre line
        c0 = int((x0 + x1) / 2 / res)
        c1 = c0 + 1
    if r1 <= r0:
        r0 = int((y0 + y1) / 2 / res)
        r1 = r0 + 1
    c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, w), min(r1, h)
    if c0 < c1 and r0 < r1:
        np.maximum(heights[r0:r1, c0:c1], top, out=heights[r0:r1, c0:c1])
