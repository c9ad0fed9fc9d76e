"""Recognise a scene (folder or video file) and fingerprint its content.

The fingerprint (SHA-256 over every file's relative path, size and bytes) is
what the ingest stage's cache key is built from, so editing, adding or
removing any file of a scene invalidates its cached ingest.
"""

import hashlib
import os
from pathlib import Path

from pastel_core.artifacts.models import SceneKind, SceneSource
from pastel_core.errors import SceneError
from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio import kubric, llff
from pastel_core.fileio.llff import image_files
from pastel_core.scenes.casual import VIDEO_SUFFIXES
from pastel_core.scenes.colmap_project import is_colmap_project
from pastel_core.scenes.transforms import is_transforms_scene

_CHUNK = 1 << 22


def detect_kind(root: Path) -> SceneKind:
    """The dataset layout of ``root`` (a scene folder, or a video file).

    Raises:
        SceneError: if ``root`` does not exist or no known layout matches.
    """
    root = Path(root)
    if root.is_file():
        if root.suffix.lower() in VIDEO_SUFFIXES:
            return SceneKind.VIDEO
        raise SceneError(root, f"a file scene must be a video ({', '.join(VIDEO_SUFFIXES)})")
    if not root.is_dir():
        raise SceneError(root, "scene folder does not exist" if not root.exists() else "is not a folder")
    if layout.dataset_json_path(root).exists() or (root / "camera").is_dir():
        return SceneKind.DYCHECK
    if kubric.is_kubric_scene(root):
        return SceneKind.KUBRIC4D
    if llff.is_llff_scene(root):
        return SceneKind.NSFF
    if is_transforms_scene(root):
        return SceneKind.TRANSFORMS
    if is_colmap_project(root):
        return SceneKind.COLMAP
    if image_files(root):
        return SceneKind.IMAGES
    raise SceneError(root, "not a recognised scene layout (expected DyCheck iPhone: dataset.json, camera/, "
                           "splits/, rgb/; Kubric-4D: scn*_p0_v*.json, frames_p0_v*/; NSFF/LLFF: "
                           "poses_bounds.npy, images/; nerfstudio / instant-ngp: transforms.json; a COLMAP project: "
                           "images/, sparse/0/; a video file; or a folder of images)")


def fingerprint_folder(root: Path) -> tuple[str, int, int]:
    """``(sha256, num_files, total_bytes)`` over all regular files under root (or of root itself when it is
    a file), in sorted relative-path order. Symbolic links to folders are not followed; a link to a file
    outside ``root`` is a ``SceneError`` (a scene reads only its own files)."""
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
        if path.is_symlink() and not path.resolve().is_relative_to(inside):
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


NOT_UTF8 = "the path is not valid UTF-8; rename the folder or file"


def printable_path(path: Path) -> str:
    """``path`` as text, undecodable bytes as ``\\xNN`` escapes (safe in JSON and on any terminal)."""
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def require_text_path(path: Path) -> Path:
    """``path``, if it is valid UTF-8 (manifests and reports are JSON); else a ``SceneError``."""
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        raise SceneError(printable_path(path), NOT_UTF8) from None
    return path


def describe_scene(root: Path) -> SceneSource:
    """A ``SceneSource`` for the folder: its kind, name and content digest."""
    root = require_text_path(Path(root).resolve())
    kind = detect_kind(root)
    sha, num_files, total = fingerprint_folder(root)
    name = root.stem if root.is_file() else root.name
    return SceneSource(kind=kind, name=name, root=str(root), fingerprint=sha,
                       num_files=num_files, total_bytes=total)
