"""Images the page shows: the house's top-down map (with its metre extent, so the page draws
paths over it), agent-view frames as PNG and episodes as GIF (``house_tour.write_video``)."""

from __future__ import annotations

import base64
import io
import os
import tempfile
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
    with _atomic(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path


def png_data_url(frame: np.ndarray) -> str:
    """An RGB frame as a ``data:image/png`` URL (for the live camera view)."""
    import imageio.v2 as imageio

    buf = io.BytesIO()
    imageio.imwrite(buf, np.ascontiguousarray(frame), format="png")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def save_episode_gif(frames: np.ndarray, path: Path, fps: int = 6) -> Path:
    with _atomic(path) as tmp:
        write_video(list(frames), tmp, fps=fps)
    return path


class _atomic:
    """A unique temporary file beside ``path`` (same suffix, hidden name), renamed onto ``path`` on success:
    a reader never sees half a file and two writers of the same name never mix their bytes."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=self.path.suffix)
        os.close(fd)
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            os.chmod(self.tmp, 0o644)
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)
        return False


def prune_files(folder: Path, keep: int, pattern: str = "*.gif") -> int:
    """Delete the least recently used files matching ``pattern`` in ``folder`` beyond ``keep``; how many went."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    files = []
    for f in folder.glob(pattern):
        if f.name.startswith("."):
            continue  # a temporary file being written
        try:
            files.append((f.stat().st_mtime_ns, f))
        except FileNotFoundError:
            continue
    files.sort()
    removed = 0
    for _, f in files[: max(0, len(files) - int(keep))]:
        f.unlink(missing_ok=True)
        removed += 1
    return removed
