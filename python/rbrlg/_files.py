"""Writing files without losing any: every output goes to a temporary file in its folder
and is renamed into place (``os.replace`` replaces a symbolic link itself, it never writes
through it to the link's target), so a reader sees the old file or the new one, never half
of one. An output folder keeps a manifest of what rbrlg wrote there (name and sha256); a
file rbrlg did not write, or that was changed since, is not replaced unless ``force``."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Iterable
from typing import Any

MANIFEST = ".rbrlg-manifest.json"


def new_file_mode() -> int:
    """The mode the process umask gives a new file (``0o666 & ~umask``): what ``open(path,
    "w")`` would give. ``mkstemp`` makes its file 0600 whatever the umask, and a rename
    keeps that, so the files rbrlg writes take this mode explicitly."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomic(path: str | os.PathLike[str], data: bytes) -> str:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.
    An existing ``path`` (file or symbolic link) is replaced, a link's target is untouched.
    The file gets the mode the umask gives a new file (colleagues can read a report)."""
    path = str(os.fspath(path))
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path) and not os.path.islink(path):
        raise IsADirectoryError(f"{path}: is a folder, not a file")
    fd, tmp = tempfile.mkstemp(prefix=".rbrlg-", suffix=".tmp", dir=folder)
    try:
        os.fchmod(fd, new_file_mode())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def check_new_file(path: str | os.PathLike[str], force: bool = False) -> None:
    """Refuse, before any work, an output file that already exists (``force`` replaces it)."""
    path = os.fspath(path)
    if os.path.lexists(path) and not force:
        raise FileExistsError(f"{path}: already exists; pass --force to replace it")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"{path}: the folder {folder} does not exist")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class OutputDir:
    """A folder that rbrlg writes a report into (see the module docstring).

    ``check(names)`` raises FileExistsError, before any work, for each name that exists and
    is not rbrlg's own unchanged output; ``write(name, data)`` writes one file atomically
    and records it in the manifest.
    """

    def __init__(self, path: str | os.PathLike[str], *, force: bool = False) -> None:
        self.path = os.fspath(path)
        self.force = force
        if os.path.lexists(self.path) and not os.path.isdir(self.path):
            raise NotADirectoryError(f"{self.path}: exists and is not a folder")

    def _manifest(self) -> dict[str, Any]:
        try:
            with open(os.path.join(self.path, MANIFEST), encoding="utf-8") as f:
                data = json.load(f)
            return data if isinstance(data, dict) else {}
        except (OSError, ValueError):
            return {}

    def _ours(self, name: str, manifest: dict[str, Any]) -> bool:
        target = os.path.join(self.path, name)
        if os.path.islink(target) or not os.path.isfile(target):
            return False
        try:
            with open(target, "rb") as f:
                return manifest.get(name) == _sha256(f.read())
        except OSError:
            return False

    def check(self, names: Iterable[str]) -> None:
        if self.force or not os.path.isdir(self.path):
            return
        manifest = self._manifest()
        clash = [n for n in names if os.path.lexists(os.path.join(self.path, n)) and not self._ours(n, manifest)]
        if clash:
            raise FileExistsError(
                f"{self.path}: {', '.join(clash)} already exist(s) and rbrlg did not write them "
                "(or they were changed since); pass --force to replace them, or choose another --out"
            )

    def write(self, name: str, data: bytes) -> str:
        os.makedirs(self.path, exist_ok=True)
        self.check([name])
        path = write_atomic(os.path.join(self.path, name), data)
        manifest = self._manifest()
        manifest[name] = _sha256(data)
        write_atomic(os.path.join(self.path, MANIFEST), json.dumps(manifest, indent=1).encode())
        return path
