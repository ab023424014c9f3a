"""Images the page shows: the house's top-down map (with its metre extent, so the page draws
paths over it), agent-view frames as PNG and episodes as GIF (``house_tour.write_video``)."""

from __future__ import annotations

import base64
import io
from pathlib import Path

import numpy as np

from pbrl.envs.houses.topdown_map import draw_top_down
from pbrl.evaluation.house_tour import write_video

MAP_MARGIN = 0.2  # metres around the house, as draw_top_down's axis limits


def map_extent(house) -> list[float]:
    """[x_min, x_max, y_min, y_max] in metres of the map image's edges."""
    return [-MAP_MARGIN, house.width + MAP_MARGIN, -MAP_MARGIN, house.depth + MAP_MARGIN]


def save_house_map(house, path: Path, pixels_per_metre: int = 48) -> Path:
    """The top-down map filling the whole image (no axes, legend or title): pixels map linearly to metres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x0, x1, y0, y1 = map_extent(house)
    fig = plt.figure(figsize=((x1 - x0) * pixels_per_metre / 100, (y1 - y0) * pixels_per_metre / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    draw_top_down(house, ax=ax)
    if ax.get_legend() is not None:
        ax.get_legend().remove()
    ax.set_title("")
    ax.set_axis_off()
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def png_data_url(frame: np.ndarray) -> str:
    """An RGB frame as a ``data:image/png`` URL (for the live camera view)."""
    import imageio.v2 as imageio

    buf = io.BytesIO()
    imageio.imwrite(buf, np.ascontiguousarray(frame), format="png")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def save_episode_gif(frames: np.ndarray, path: Path, fps: int = 6) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_video(list(frames), path, fps=fps)
