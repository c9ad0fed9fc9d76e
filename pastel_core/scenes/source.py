"""Recognise a scene (folder or video file) and fingerprint its content.

The fingerprint (SHA-256 over every file's relative path, size and bytes) is
what the ingest stage's cache key is built from, so editing, adding or
removing any file of a scene invalidates its cached ingest.
"""

import os
from pathlib import Path

from pastel_core.artifacts.models import SceneKind, SceneSource
from pastel_core.errors import SceneError
from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio import kubric, llff
from pastel_core.fileio.fingerprint import fingerprint_folder
from pastel_core.fileio.llff import image_files
from pastel_core.scenes.casual import VIDEO_SUFFIXES
from pastel_core.scenes.colmap_project import is_colmap_project
from pastel_core.scenes.transforms import is_transforms_scene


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
