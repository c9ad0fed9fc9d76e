"""Readers for the synth tests: plain json / numpy / read_png, and the
reader-side DyCheck converters (so the writer is checked against them)."""

import json
from pathlib import Path

import numpy as np
import torch

from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio.images import read_png
from pastel_core.geometry.convert import cam_from_world_from_nerfies, intrinsics_from_nerfies


def load_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def split_names(root: Path, split: str) -> list[str]:
    return load_json(layout.split_path(root, split))["frame_names"]


def load_camera(root: Path, item: str) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
    """``(cam_from_world, K at 1x, (W, H))`` of a camera JSON, pastel conventions."""
    cam = load_json(layout.camera_path(root, item))
    cam_from_world = cam_from_world_from_nerfies(torch.tensor(cam["orientation"]), torch.tensor(cam["position"]))
    K = intrinsics_from_nerfies(
        cam["focal_length"], tuple(cam["principal_point"]), cam["skew"], cam["pixel_aspect_ratio"]
    )
    return cam_from_world, K, tuple(cam["image_size"])


def load_depth(root: Path, factor: int, item: str) -> np.ndarray:
    return np.load(layout.depth_path(root, factor, item))


def load_rgb(root: Path, factor: int, item: str) -> np.ndarray:
    return read_png(layout.rgb_path(root, factor, item))


def load_mask(root: Path, factor: int, item: str) -> np.ndarray:
    return read_png(layout.dynamic_mask_path(root, factor, item))
