"""A corpus of broken inputs: each case breaks a copy of a good scene (or builds a bad one) in one way, and
says which typed error must come out, for which file, with what words (docs/reliability.md lists them)."""

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pastel_core.errors import SceneError, StageError


@dataclass(frozen=True)
class Case:
    name: str
    base: str  # "dycheck" | "video" | "images" | "kubric" | "nsff" | "none": what the breaker starts from
    breaker: Callable[[Path], Path]  # (a private copy of the base) -> the scene path to ingest
    path_suffix: str  # the error's path ends with this
    match: str  # regex the message must match
    error: type = SceneError
    through: str = "ingest"  # the stage the error comes from (the stages before it run first)


def _first(folder: Path, pattern: str) -> Path:
    return sorted(folder.glob(pattern))[0]


def _edit_json(path: Path, edit: Callable[[dict], None]) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _on(rel: str, action: Callable[[Path], None]) -> Callable[[Path], Path]:
    def breaker(scene: Path) -> Path:
        action(scene / rel)
        return scene
    return breaker


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:40])


def _crop(path: Path) -> None:
    cv2.imwrite(str(path), cv2.imread(str(path), cv2.IMREAD_UNCHANGED)[:-2])


def _fill(path: Path, value: int) -> None:
    cv2.imwrite(str(path), np.full_like(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), value))


def _depth(edit: Callable[[np.ndarray], np.ndarray]) -> Callable[[Path], None]:
    return lambda path: np.save(path, edit(np.load(path)))


def _set_nan(d):
    d = d.copy()
    d.flat[5] = np.nan
    return d


def _symlink_out(path: Path) -> None:
    outside = path.parents[3] / f"outside-{path.name}"
    shutil.copy(path, outside)
    path.unlink()
    path.symlink_to(outside)


def _not_utf8_name(scene: Path) -> Path:
    renamed = Path(os.fsdecode(os.fsencode(scene.parent) + b"/sc\xe9ne"))
    scene.rename(renamed)
    return renamed


def _frames(scene: Path) -> list[np.ndarray]:
    return [cv2.imread(str(p)) for p in sorted((scene / "rgb" / "1x").glob("*.png"))]


def _video(frames: list[np.ndarray], path: Path) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, frames[0].shape[1::-1])
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path


def _images(frames: list[np.ndarray], folder: Path) -> Path:
    folder.mkdir()
    for i, frame in enumerate(frames):
        cv2.imwrite(str(folder / f"{i:04d}.png"), frame)
    return folder


def _empty(scene: Path) -> Path:
    shutil.rmtree(scene)
    scene.mkdir()
    (scene / "notes.txt").write_text("no frames here\n")
    return scene


def _file(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _unlink(path: Path) -> None:
    path.unlink()


#: An MP4 cut off after its header (an interrupted download): FFmpeg finds no ``moov`` atom.
TRUNCATED_MP4 = b"\x00\x00\x00\x18ftypisom\x00\x00\x02\x00isomiso2" + bytes(range(256)) * 16

CASES: list[Case] = [
    # DyCheck iPhone layout: images
    Case("png-truncated", "dycheck", _on("rgb/2x/1_00000.png", _truncate), "rgb/2x/1_00000.png", "decodable"),
    Case("png-not-an-image", "dycheck", _on("rgb/2x/0_00001.png", lambda p: p.write_text("hello")),
         "rgb/2x/0_00001.png", "decodable"),
    Case("png-missing", "dycheck", _on("rgb/2x/0_00002.png", _unlink), "rgb/2x/0_00002.png", "missing"),
    Case("png-other-size", "dycheck", _on("rgb/2x/0_00003.png", _crop), "rgb/2x/0_00003.png", "size"),
    Case("png-20000-px-wide", "dycheck",
         _on("rgb/2x/0_00000.png", lambda p: cv2.imwrite(str(p), np.zeros((2, 20000, 3), np.uint8))),
         "rgb/2x/0_00000.png", "size 20000x2"),
    Case("png-symlink-out-of-scene", "dycheck", _on("rgb/2x/0_00004.png", _symlink_out), "rgb/2x/0_00004.png",
         "symbolic link leaves the scene folder"),
    # cameras
    Case("camera-missing", "dycheck", _on("camera/0_00001.json", _unlink), "camera/0_00001.json", "missing"),
    Case("camera-malformed-json", "dycheck", _on("camera/0_00002.json", lambda p: p.write_text('{"orientation": [')),
         "camera/0_00002.json", "malformed JSON"),
    Case("camera-not-utf8-bytes", "dycheck", _on("camera/0_00002.json", lambda p: p.write_bytes(b"\xff\xfe{}")),
         "camera/0_00002.json", "malformed JSON|UTF-8"),
    Case("camera-key-missing", "dycheck",
         _on("camera/0_00003.json", lambda p: _edit_json(p, lambda c: c.pop("focal_length"))),
         "camera/0_00003.json", "focal_length"),
    Case("camera-not-a-rotation", "dycheck",
         _on("camera/0_00000.json", lambda p: _edit_json(p, lambda c: c.update(
             orientation=[[2, 0, 0], [0, 1, 0], [0, 0, 1]]))), "camera/0_00000.json", "not a rotation"),
    Case("camera-nan-position", "dycheck",
         _on("camera/0_00000.json", lambda p: _edit_json(p, lambda c: c["position"].__setitem__(0, float("nan")))),
         "camera/0_00000.json", "finite number"),
    Case("camera-negative-focal", "dycheck",
         _on("camera/0_00001.json", lambda p: _edit_json(p, lambda c: c.update(focal_length=-5.0))),
         "camera/0_00001.json", "greater than 0"),
    # depth
    Case("depth-nan", "dycheck", _on("depth/2x/0_00002.npy", _depth(_set_nan)), "depth/2x/0_00002.npy",
         "non-finite"),
    Case("depth-negative", "dycheck", _on("depth/2x/0_00001.npy", _depth(lambda d: d - d.max() - 1)),
         "depth/2x/0_00001.npy", "negative"),
    Case("depth-all-zero", "dycheck", _on("depth/2x/0_00000.npy", _depth(np.zeros_like)), "depth/2x/0_00000.npy",
         "no valid depth"),
    Case("depth-other-shape", "dycheck", _on("depth/2x/0_00003.npy", _depth(lambda d: d[:-3])),
         "depth/2x/0_00003.npy", "size"),
    Case("depth-not-npy", "dycheck", _on("depth/2x/0_00001.npy", lambda p: p.write_bytes(b"not numpy")),
         "depth/2x/0_00001.npy", "not a readable .npy"),
    Case("depth-pickled-object", "dycheck",
         _on("depth/2x/0_00001.npy", lambda p: np.save(p, np.array([{"x": 1}], dtype=object), allow_pickle=True)),
         "depth/2x/0_00001.npy", "not a readable .npy"),
    Case("depth-missing", "dycheck", _on("depth", shutil.rmtree), "depth/2x/0_00000.npy",
         "training depth is missing|depth file is missing"),
    # scene metadata
    Case("dataset-json-malformed", "dycheck", _on("dataset.json", lambda p: p.write_text("{")), "dataset.json",
         "malformed JSON"),
    Case("dataset-json-missing", "dycheck", _on("dataset.json", _unlink), "dataset.json", "missing"),
    Case("scene-json-missing", "dycheck", _on("scene.json", _unlink), "scene.json", "missing"),
    Case("extra-json-wrong-content", "dycheck", _on("extra.json", lambda p: p.write_text('{"up": [0, 0, 1]}')),
         "extra.json", "unexpected content"),
    Case("split-disagrees", "dycheck",
         _on("splits/train.json", lambda p: _edit_json(p, lambda s: s.update({k: v[:-1] for k, v in s.items()}))),
         "splits/train.json", "dataset.json"),
    Case("frame-id-escapes-the-scene", "dycheck",
         _on("dataset.json", lambda p: _edit_json(p, lambda d: d.update(ids=["../../../etc/passwd", *d["ids"][1:]]))),
         "dataset.json", "unexpected content"),
    Case("scene-name-not-utf8", "dycheck", _not_utf8_name, "sc\\xe9ne", "not valid UTF-8"),
    Case("empty-folder", "dycheck", _empty, "", "not a recognised scene layout"),
    # videos and image folders
    Case("video-undecodable", "none", lambda d: _file(d / "x.mp4", TRUNCATED_MP4), "x.mp4", "cannot open"),
    Case("video-empty-file", "none", lambda d: _file(d / "x.mp4", b""), "x.mp4", "cannot open"),
    Case("video-one-frame", "dycheck", lambda d: _video(_frames(d)[:1], d.parent / "one.mp4"), "one.mp4",
         "need at least 2"),
    Case("images-one-frame", "dycheck", lambda d: _images(_frames(d)[:1], d.parent / "one"), "one",
         "need at least 2"),
    Case("images-other-sizes", "dycheck",
         lambda d: _images([f if i != 2 else f[:-4] for i, f in enumerate(_frames(d))], d.parent / "mixed"),
         "mixed/0002.png", "size"),
    Case("video-static-camera", "dycheck", lambda d: _video([_frames(d)[0]] * 12, d.parent / "static.mp4"), "",
         "the camera does not move", error=StageError, through="estimate"),
    Case("video-textureless", "none",
         lambda d: _video([np.full((120, 160, 3), 128, np.uint8)] * 12, d / "flat.mp4"), "",
         "no usable correspondence", error=StageError, through="estimate"),
    # data every file of which is readable, that a later stage cannot use
    Case("masks-all-moving", "dycheck", _on("mask", lambda d: [_fill(p, 255) for p in d.rglob("*.png")]), "",
         "no training frame has a static pixel", error=StageError, through="expand"),
    # Kubric-4D and NSFF
    Case("kubric-metadata-malformed", "kubric", lambda d: _file(_first(d, "*_p0_v0.json"), b"[").parent,
         "_p0_v0.json", "malformed JSON"),
    Case("nsff-bounds-wrong-shape", "nsff", _on("poses_bounds.npy", lambda p: np.save(p, np.zeros((3, 5)))),
         "poses_bounds.npy", r"expected \(N, 17\)"),
]
