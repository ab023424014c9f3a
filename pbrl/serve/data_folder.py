"""The app's data folder: every file the web interface reads or writes lies inside it.

Names arriving in requests are relative paths; :meth:`DataFolder.resolve` refuses absolute paths,
``..`` components, odd characters and anything that resolves (through symlinks) outside the root,
so a request can never name a file elsewhere on the machine.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path, PurePosixPath

_PART = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")


class UnsafePathError(ValueError):
    """A request named a path outside the data folder (or one that is not a plain relative name)."""


class DataFolder:
    """Root folder of the web interface's files (demonstrations, sessions, weights, rollout cache)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root).expanduser().resolve()
        self.root.mkdir(parents=True, exist_ok=True)

    def resolve(self, name: str) -> Path:
        """The absolute path of the relative ``name`` inside the root (UnsafePathError otherwise)."""
        if not isinstance(name, str) or not name.strip():
            raise UnsafePathError("empty path: name a file inside the data folder")
        if "\\" in name or name.startswith("/") or PurePosixPath(name).is_absolute() or re.match(r"^[A-Za-z]:", name):
            raise UnsafePathError(f"absolute path {name!r} refused: paths are relative to the data folder")
        parts = PurePosixPath(name).parts
        if ".." in parts:
            raise UnsafePathError(f"path {name!r} refused: '..' would leave the data folder")
        for p in parts:
            if not _PART.match(p):
                raise UnsafePathError(f"path {name!r} refused: the part {p!r} is not a plain file name "
                                      "(letters, digits, '.', '_', '-'; not starting with '.')")
        path = self.root.joinpath(*parts)
        real = path.resolve()
        if real != self.root and self.root not in real.parents:
            raise UnsafePathError(f"path {name!r} refused: it resolves outside the data folder (symlink)")
        return real

    def relative(self, path: Path) -> str:
        return Path(path).resolve().relative_to(self.root).as_posix()

    def write_json(self, name: str, obj, *, overwrite: bool = False) -> Path:
        path = self.resolve(name)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{name!r} already exists in the data folder; choose another name")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(obj, indent=1))
        tmp.replace(path)
        return path

    def read_json(self, name: str):
        path = self.resolve(name)
        if not path.is_file():
            raise FileNotFoundError(f"no file {name!r} in the data folder")
        try:
            return json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{name!r} is not a JSON file: {e}") from None
