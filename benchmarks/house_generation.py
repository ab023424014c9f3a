"""ms per generated house (layout, furniture, grid, visibility check of every target) beside the
navigation-grid rebuild of the same houses in the same run (the baseline).

    .venv/bin/python benchmarks/house_generation.py [--houses 100]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pbrl.envs.houses import generate_house, get_preset
from pbrl.envs.houses.grid import NavigationGrid


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--houses", type=int, default=100)
    args = ap.parse_args()
    print(f"{'preset':9} {'ms/house':>9} {'median':>7} {'max':>6} {'grid ms':>8} {'house / grid':>13}")
    for name in ("procthor", "robothor"):
        seeds = list(get_preset(name).seeds("val" if name == "procthor" else "train"))
        seeds = [seeds[i % len(seeds)] for i in range(args.houses)]
        gen, grid = [], []
        for s in seeds:
            t = time.perf_counter()
            h = generate_house(s, name)
            gen.append(time.perf_counter() - t)
            t = time.perf_counter()
            NavigationGrid.from_house(h)
            grid.append(time.perf_counter() - t)
        g, b = 1000 * np.array(gen), 1000 * np.array(grid)
        print(
            f"{name:9} {g.mean():>9.0f} {np.median(g):>7.0f} {g.max():>6.0f} {b.mean():>8.1f} {g.mean() / b.mean():>12.1f}x"
        )


if __name__ == "__main__":
    main()
