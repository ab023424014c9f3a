"""Top-down map of a house: rooms, walls, doors, reachable area, objects by category, agent paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pbrl.envs.houses.categories import CATEGORIES, PROCTHOR_TARGETS
from pbrl.envs.houses.house import House

ROOM_TINT = {
    "kitchen": (1.0, 0.93, 0.80),
    "living_room": (0.86, 0.93, 1.0),
    "bedroom": (0.93, 0.88, 1.0),
    "bathroom": (0.82, 1.0, 0.95),
}


def draw_top_down(
    house: House,
    paths: dict[str, np.ndarray] | None = None,
    ax=None,
    title: str | None = None,
    highlight: str | None = None,
):
    """Draw ``house`` on a matplotlib axis; ``paths`` maps a label to an [T, 2] array of (x, y)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    if ax is None:
        fig, ax = plt.subplots(figsize=(max(4.0, house.width * 0.9) + 2.5, max(4.0, house.depth * 0.9)))
    else:
        fig = ax.figure
    grid = house.grid
    for r in house.rooms:
        ax.add_patch(Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, color=ROOM_TINT[r.room_type], zorder=0))
        ax.text(
            (r.x0 + r.x1) / 2,
            r.y1 - 0.25,
            r.room_type.replace("_", " "),
            ha="center",
            va="top",
            fontsize=7,
            color="0.35",
            zorder=5,
        )
    reach = np.ma.masked_where(~grid.reachable, np.ones(grid.shape))
    ax.imshow(
        reach,
        origin="lower",
        extent=(0, grid.shape[1] * grid.resolution, 0, grid.shape[0] * grid.resolution),
        cmap="Greens",
        alpha=0.18,
        vmin=0,
        vmax=1.5,
        zorder=1,
        interpolation="nearest",
    )
    for w in house.walls:
        if w.z0 > 0:
            continue
        ax.add_patch(Rectangle((w.x0, w.y0), w.x1 - w.x0, w.y1 - w.y0, color="0.15", zorder=3))
    for i, d in enumerate(house.doors):  # grey dashes: no colour of the paths' palette (Set1)
        dx, dy = (d.width / 2, 0) if d.axis == "x" else (0, d.width / 2)
        ax.plot(
            [d.x - dx, d.x + dx],
            [d.y - dy, d.y + dy],
            color="0.55",
            lw=3,
            linestyle=(0, (1.5, 1)),
            zorder=4,
            label="door" if i == 0 else None,
        )
    cmap = matplotlib.colormaps["tab20"]
    shown = set()
    for o in house.objects:
        lo, hi = o.bbox_min, o.bbox_max
        is_target = o.category in house.target_categories
        if is_target:
            k = PROCTHOR_TARGETS.index(o.category) if o.category in PROCTHOR_TARGETS else 0
            col = cmap(k % 20)
            lbl = o.category if o.category not in shown else None
            shown.add(o.category)
            lw = 2.5 if highlight == o.category else 0.8
            ax.add_patch(
                Rectangle(
                    (lo[0], lo[1]),
                    hi[0] - lo[0],
                    hi[1] - lo[1],
                    facecolor=col,
                    edgecolor="k",
                    lw=lw,
                    zorder=7 if o.parent >= 0 else 6,
                    label=lbl,
                )
            )
        else:
            ax.add_patch(
                Rectangle(
                    (lo[0], lo[1]),
                    hi[0] - lo[0],
                    hi[1] - lo[1],
                    facecolor=_furniture_colour(o.category),
                    edgecolor="0.3",
                    lw=0.5,
                    alpha=0.6,
                    zorder=5,
                )
            )
    for i, (label, xy) in enumerate((paths or {}).items()):
        xy = np.asarray(xy)
        if len(xy) == 0:
            continue
        ax.plot(xy[:, 0], xy[:, 1], lw=1.8, zorder=9, label=label, color=matplotlib.colormaps["Set1"](i % 9))
        ax.scatter(xy[:1, 0], xy[:1, 1], marker="o", s=40, color="k", zorder=10)
        ax.scatter(
            xy[-1:, 0],
            xy[-1:, 1],
            marker="*",
            s=80,
            color=matplotlib.colormaps["Set1"](i % 9),
            edgecolor="k",
            zorder=10,
        )
    ax.set_xlim(-0.2, house.width + 0.2)
    ax.set_ylim(-0.2, house.depth + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{house.preset} house {house.seed}", fontsize=9)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7, frameon=False)
    return fig


def save_top_down(house: House, path: str | Path, **kw) -> Path:
    fig = draw_top_down(house, **kw)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return Path(path)


def _furniture_colour(category: str):
    """A procedural category's own colour; grey for names outside our table (AI2-THOR furniture)."""
    spec = CATEGORIES.get(category)
    return spec.colors[0] if spec is not None else "0.55"
