"""Paths of the DyCheck iPhone scene layout, as its authors ship it, plus
pastel's documented extensions. The reader (``fileio/dycheck.py``) and the
synthetic scene writer both use these functions, so they cannot disagree.

DyCheck (KAIR-BAIR/dycheck ``docs/DATASETS.md``)::

    camera/<id>.json                 Nerfies camera, 1x image size
    rgb/{1x,2x}/<id>.png             RGBA uint8
    depth/{1x,2x}/<id>.npy           train only; (H, W, 1) float32 z-depth, raw world units
    covisible/2x/val/<id>.png        val only; 0/255
    splits/{train,val}.json          {frame_names, camera_ids, time_ids}
    dataset.json metadata.json scene.json extra.json

``<id>`` is ``<camera_id>_<time_id:05d>``: camera 0 trains, 1 and 2 validate.

pastel extensions (absent from real DyCheck scenes; every reader treats them
as optional)::

    mask/{1x,2x}/<id>.png            dynamic mask, 255 = moving object
    covisible/2x/<split>/<id>.png    also for split "beyond"
    unseen/2x/<split>/<id>.png       255 = surface that no training frame saw
    splits/beyond.json               extra evaluation views (camera ids >= 3)
    pastel_synth.json                provenance of a generated scene
"""

from pathlib import Path

SPLITS = ("train", "val")
EXTRA_SPLITS = ("beyond",)
FACTORS = (1, 2)


def item_id(camera_id: int, time_id: int) -> str:
    """``<camera_id>_<time_id:05d>``, DyCheck's frame name."""
    return f"{camera_id}_{time_id:05d}"


def camera_path(root: Path, item: str) -> Path:
    return Path(root) / "camera" / f"{item}.json"


def rgb_path(root: Path, factor: int, item: str) -> Path:
    return Path(root) / "rgb" / f"{factor}x" / f"{item}.png"


def depth_path(root: Path, factor: int, item: str) -> Path:
    return Path(root) / "depth" / f"{factor}x" / f"{item}.npy"


def dynamic_mask_path(root: Path, factor: int, item: str) -> Path:
    return Path(root) / "mask" / f"{factor}x" / f"{item}.png"


def covisible_path(root: Path, factor: int, split: str, item: str) -> Path:
    return Path(root) / "covisible" / f"{factor}x" / split / f"{item}.png"


def unseen_path(root: Path, factor: int, split: str, item: str) -> Path:
    return Path(root) / "unseen" / f"{factor}x" / split / f"{item}.png"


def split_path(root: Path, split: str) -> Path:
    return Path(root) / "splits" / f"{split}.json"


def dataset_json_path(root: Path) -> Path:
    return Path(root) / "dataset.json"


def metadata_json_path(root: Path) -> Path:
    return Path(root) / "metadata.json"


def scene_json_path(root: Path) -> Path:
    return Path(root) / "scene.json"


def extra_json_path(root: Path) -> Path:
    return Path(root) / "extra.json"


def synth_json_path(root: Path) -> Path:
    return Path(root) / "pastel_synth.json"
