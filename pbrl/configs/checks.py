"""Checks of config values shared by the library and the commands: a number within bounds and an
output path that can be written, each error naming the config key (``ValueError``/``OSError``)."""

from __future__ import annotations

import tempfile
from pathlib import Path


def check_writable(path, key: str, *, directory: bool = False) -> Path:
    """Refuse (OSError naming ``key``) an output path that cannot be written: its nearest existing
    ancestor must be a folder that takes a new file (probed with a temporary file, removed at once),
    and an existing ``path`` must be a file (``directory``: a folder). Leaves nothing behind, so it
    can run before any work."""
    path = Path(str(path)).expanduser()
    if path.exists() and path.is_dir() and not directory:
        raise IsADirectoryError(f"{key}={path} is a folder; give a file path")
    if path.exists() and not path.is_dir() and directory:
        raise NotADirectoryError(f"{key}={path} is a file; give a folder path")
    ancestor = next((p for p in (path, *path.parents) if p.exists()), None)
    target = ancestor if (ancestor is not None and ancestor != path) else (path if directory else path.parent)
    if target is None or not target.is_dir():
        raise NotADirectoryError(f"{key}={path} cannot be created: {target} is not a folder")
    try:  # a real probe (root passes os.access everywhere, /proc and read-only mounts do not take files)
        with tempfile.TemporaryFile(dir=target):
            pass
    except OSError as e:
        raise PermissionError(
            f"{key}={path} is not writable: cannot create files in {target} ({e.strerror or type(e).__name__})"
        ) from None
    return path


def check_number(c: dict, key: str, kind=int, low=None, high=None):
    """``c[key]`` (a dotted key) as ``kind`` within [low, high]; ValueError naming the key otherwise."""
    node = c
    for part in key.split("."):
        node = node[part]
    try:
        if isinstance(node, bool) or (kind is int and isinstance(node, float) and not node.is_integer()):
            raise ValueError
        value = kind(node)
        if kind is float and value != value:  # NaN
            raise ValueError
    except (TypeError, ValueError):
        raise ValueError(f"{key} must be {'an integer' if kind is int else 'a number'}, got {node!r}") from None
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = (
            f"in [{low}, {high}]"
            if low is not None and high is not None
            else (f">= {low}" if low is not None else f"<= {high}")
        )
        raise ValueError(f"{key} must be {bounds}, got {node!r}")
    return value
