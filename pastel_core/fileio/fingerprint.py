"""Content fingerprints: of a scene's files (its identity in cache keys and reports), and of the local model
files a stage reads (weights, model code), so that the same files under another path give the same cache
key and a changed, added or missing file a new one."""

import functools
import hashlib
import os
from collections.abc import Mapping
from pathlib import Path

from pastel_core.errors import SceneError

_CHUNK = 1 << 22


def fingerprint_folder(root: Path, confined: bool = True) -> tuple[str, int, int]:
    """``(sha256, num_files, total_bytes)`` over all regular files under root (or of root itself when it is
    a file), in sorted relative-path order. Symbolic links to folders are not followed; with ``confined``, a
    link to a file outside ``root`` is a ``SceneError`` (a scene reads only its own files), without it the
    file it points to counts (a model folder of links into a download cache)."""
    root = Path(root)
    digest = hashlib.sha256()
    num_files = total = 0
    entries: list[str] = []
    if root.is_file():
        entries, root = [root.name], root.parent
    for dirpath, dirnames, filenames in os.walk(root) if not entries else ():
        dirnames.sort()
        for name in filenames:
            entries.append(os.path.relpath(os.path.join(dirpath, name), root))
    inside = root.resolve()
    for rel in sorted(entries):
        path = root / rel
        if confined and path.is_symlink() and not path.resolve().is_relative_to(inside):
            raise SceneError(path, f"symbolic link leaves the scene folder (to {path.resolve()})")
        if not path.is_file():
            continue
        size = path.stat().st_size
        digest.update(rel.encode("utf-8", "surrogateescape") + b"\0" + str(size).encode() + b"\0")
        with open(path, "rb") as handle:
            while chunk := handle.read(_CHUNK):
                digest.update(chunk)
        num_files += 1
        total += size
    return digest.hexdigest(), num_files, total


def _stat_signature(root: Path) -> tuple:
    """What changes when a file under ``root`` is written, added or removed: names, sizes, mtimes."""
    if root.is_file():
        st = root.stat()
        return ((root.name, st.st_size, st.st_mtime_ns),)
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for name in sorted(filenames):
            path = Path(dirpath, name)
            try:
                st = path.stat()
            except OSError:
                continue
            out.append((os.path.relpath(path, root), st.st_size, st.st_mtime_ns))
    return tuple(out)


@functools.lru_cache(maxsize=64)
def _content_digest(root: str, signature: tuple) -> str:
    del signature  # part of the memo's key only: a rewritten file is hashed again
    return fingerprint_folder(Path(root), confined=False)[0]


def model_files_fingerprint(files: Mapping[str, Path | None]) -> str:
    """One digest over the named model files or folders: each one's content (read once per process while
    its names, sizes and modification times stay), ``missing`` where the path does not exist, ``none``
    where no path is given. Paths themselves do not count."""
    digest = hashlib.sha256()
    for name in sorted(files):
        path = files[name]
        if path is None:
            state = "none"
        elif not Path(path).exists():
            state = "missing"
        else:
            resolved = Path(path).resolve()
            state = _content_digest(str(resolved), _stat_signature(resolved))
        digest.update(f"{name}={state}\0".encode())
    return digest.hexdigest()
