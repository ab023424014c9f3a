"""House proportions and how often the release's safety term fires in them.

Per preset, over ``--houses`` houses and ``--positions`` reachable positions (the same number drawn
uniformly from the reachable cells of each house, so each house weighs the same):

- fraction firing: positions whose 13x13 safety window (0.25 m cells, world-aligned, +/-1.5 m, as
  ``NavigationTask.unreachable_in_window``) holds more than 55 (the release's threshold) / 100
  (``cpu_quick``'s former threshold) unreachable cell centres, cells beyond the house counting as
  unreachable; and the median count c. Beside the sampled figure, the same fraction over every
  reachable cell: per house then averaged over houses ("all cells"), and pooled over the preset's
  houses, so that large houses weigh more ("pooled");
- room sizes: mean area, mean short / long side, per room type and overall; mean house floor area;
- clear floor: reachable area (cells where the agent's 0.18 m disk fits) / floor area;
- door widths (narrowest / widest opening);
- generation ms/house beside rebuilding the navigation grid of the same houses in the same run
  (the baseline, as ``benchmarks/house_generation.py``): the speed figure is the ratio.

    .venv/bin/python benchmarks/house_proportions.py [--houses 40] [--positions 2000] [--presets procthor robothor small]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pbrl.envs.houses import generate_house, get_preset
from pbrl.envs.houses.grid import NavigationGrid

THRESHOLDS = (55, 100)
WINDOW, CELL = 13, 0.25  # ObjectiveConfig.safety_window / safety_cell


def window_counts(grid, xy: np.ndarray) -> np.ndarray:
    """Unreachable cell centres in the safety window around each position xy [P, 2] (beyond the
    house: unreachable), looked up as the env does (floor(xy / res), no interpolation)."""
    half = WINDOW // 2
    k = np.arange(-half, half + 1) * CELL
    gy, gx = np.meshgrid(k, k, indexing="ij")
    pts = xy[:, None, :] + np.stack([gx.ravel(), gy.ravel()], -1)[None]
    r = np.floor(pts[..., 1] / grid.resolution).astype(np.int64)
    c = np.floor(pts[..., 0] / grid.resolution).astype(np.int64)
    h, w = grid.shape
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    reach = np.zeros(r.shape, bool)
    reach[inside] = grid.reachable[r[inside], c[inside]]
    return (~reach).sum(-1)


def seeds_of(name: str, n: int) -> list[int]:
    p = get_preset(name)
    seeds = list(p.seeds("val")) + (list(p.seeds("train")) if name == "robothor" else [])
    return [seeds[i % len(seeds)] for i in range(n)]


def measure(name: str, houses: int, positions: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    per_house = -(-positions // houses)
    gen, grid_ms, counts, clear, floor, exact, pooled = [], [], [], [], [], [], [0, 0]
    rooms: dict[str, list[tuple[float, float]]] = {}
    doors = []
    for s in seeds_of(name, houses):
        t = time.perf_counter()
        h = generate_house(s, name)
        g = h.grid  # generation includes the grid (the generator's own checks build it)
        gen.append(time.perf_counter() - t)
        t = time.perf_counter()
        NavigationGrid.from_house(h)
        grid_ms.append(time.perf_counter() - t)
        cells = np.argwhere(g.reachable)
        pick = cells[rng.integers(len(cells), size=per_house)]
        counts.append(window_counts(g, g.cell_to_world(pick)))
        every = window_counts(g, g.cell_to_world(cells)) > THRESHOLDS[0]
        exact.append(every.mean())
        pooled[0] += int(every.sum())
        pooled[1] += len(every)
        area = sum(r.area for r in h.rooms)
        floor.append(area)
        clear.append(len(cells) * g.resolution**2 / area)
        for r in h.rooms:
            w, d = r.x1 - r.x0, r.y1 - r.y0
            rooms.setdefault(r.room_type, []).append((min(w, d), max(w, d)))
        doors += [d.width for d in h.doors]
    c = np.concatenate(counts)
    return {
        "preset": name,
        "houses": houses,
        "positions": len(c),
        "fire": {t: float((c > t).mean()) for t in THRESHOLDS},
        "median_c": float(np.median(c)),
        "fire_all": float(np.mean(exact)),
        "fire_pooled": pooled[0] / pooled[1],
        "rooms": {k: np.asarray(v) for k, v in rooms.items()},
        "floor": float(np.mean(floor)),
        "floor_max": float(np.max(floor)),
        "clear": float(np.mean(clear)),
        "doors": (float(min(doors)), float(max(doors))) if doors else (0.0, 0.0),
        "gen_ms": 1000 * float(np.mean(gen)),
        "grid_ms": 1000 * float(np.mean(grid_ms)),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--houses", type=int, default=40)
    ap.add_argument("--positions", type=int, default=4000)
    ap.add_argument("--presets", nargs="+", default=["procthor", "robothor", "small"])
    args = ap.parse_args()
    results = [measure(p, args.houses, args.positions) for p in args.presets]
    print(
        f"{'preset':9} {'houses':>6} {'pos':>5} {'fire>55':>8} {'all':>6} {'pooled':>7} {'fire>100':>9} {'median c':>9} "
        f"{'room m2':>8} {'short':>6} {'long':>5} {'house m2':>9} {'max m2':>7} {'clear':>6} {'doors m':>10} "
        f"{'ms/house':>9} {'grid ms':>8} {'house/grid':>11}"
    )
    for r in results:
        sides = np.concatenate(list(r["rooms"].values()))
        print(
            f"{r['preset']:9} {r['houses']:>6} {r['positions']:>5} {r['fire'][55]:>8.3f} {r['fire_all']:>6.3f} "
            f"{r['fire_pooled']:>7.3f} {r['fire'][100]:>9.3f} "
            f"{r['median_c']:>9.0f} {np.mean(sides.prod(1)):>8.1f} {sides[:, 0].mean():>6.2f} {sides[:, 1].mean():>5.2f} "
            f"{r['floor']:>9.1f} {r['floor_max']:>7.1f} {r['clear']:>6.3f} {r['doors'][0]:>4.2f}-{r['doors'][1]:<5.2f} "
            f"{r['gen_ms']:>9.1f} {r['grid_ms']:>8.2f} {r['gen_ms'] / r['grid_ms']:>10.1f}x"
        )
    print("\nroom sizes (m): mean area, mean short x long side, [min short side, max long side], count")
    for r in results:
        parts = []
        for t in ("living_room", "kitchen", "bedroom", "bathroom"):
            if t in r["rooms"]:
                v = r["rooms"][t]
                parts.append(
                    f"{t} {v.prod(1).mean():.1f} m2 {v[:, 0].mean():.2f}x{v[:, 1].mean():.2f} "
                    f"[{v[:, 0].min():.2f}, {v[:, 1].max():.2f}] n={len(v)}"
                )
        print(f"{r['preset']:9} " + "; ".join(parts))


if __name__ == "__main__":
    main()
