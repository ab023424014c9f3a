"""The app's data folder: every file the web interface reads or writes lies inside it.

Names arriving in requests are relative paths; :meth:`DataFolder.resolve` refuses absolute paths,
``..`` components, odd characters and anything that resolves (through symlinks) outside the root,
so a request can never name a file elsewhere on the machine.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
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
                raise UnsafePathError(
                    f"path {name!r} refused: the part {p!r} is not a plain file name "
                    "(letters, digits, '.', '_', '-'; not starting with '.')"
                )
        path = self.root.joinpath(*parts)
        real = path.resolve()
        if real != self.root and self.root not in real.parents:
            raise UnsafePathError(f"path {name!r} refused: it resolves outside the data folder (symlink)")
        return real

    def relative(self, path: Path) -> str:
        return Path(path).resolve().relative_to(self.root).as_posix()

    def write_json(self, name: str, obj, *, overwrite: bool = False) -> Path:
        """Write ``obj`` as JSON to ``name``: a unique temporary file, then a rename. Without ``overwrite``
        the final step is a hard link, which fails if the name exists – also when another request
        created it a moment ago (no check-then-write race)."""
        path = self.resolve(name)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{name!r} already exists in the data folder; choose another name")
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(obj, indent=1))
            os.chmod(tmp, 0o644)
            if overwrite:
                os.replace(tmp, path)
            else:
                try:
                    os.link(tmp, path)
                except FileExistsError:
                    raise FileExistsError(f"{name!r} already exists in the data folder; choose another name") from None
                except OSError:  # a file system without hard links: claim the name, then rename onto it
                    try:
                        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
                    except FileExistsError:
                        raise FileExistsError(
                            f"{name!r} already exists in the data folder; choose another name"
                        ) from None
                    os.replace(tmp, path)
        finally:
            Path(tmp).unlink(missing_ok=True)
        return path

    def claim_folder(self, name: str) -> Path:
        """Create the folder ``name`` (its parents as needed); FileExistsError if it exists. ``mkdir`` is
        atomic, so of several requests for the same name exactly one gets it."""
        path = self.resolve(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            path.mkdir()
        except FileExistsError:
            raise FileExistsError(f"{name!r} already exists in the data folder; choose another name") from None
        return path

    def remove_folder(self, name: str) -> None:
        """Delete the folder ``name`` and what is in it (a claim whose writing failed)."""
        path = self.resolve(name)
        if path != self.root:
            shutil.rmtree(path, ignore_errors=True)

    def temporary_beside(self, name: str) -> Path:
        """A new, unique hidden file name beside ``name`` with its suffix (not reachable through requests)."""
        path = self.resolve(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
        os.close(fd)
        return Path(tmp)

    def read_json(self, name: str):
        path = self.resolve(name)
        if not path.is_file():
            raise FileNotFoundError(f"no file {name!r} in the data folder")
        try:
            return json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{name!r} is not a JSON file: {e}") from None
