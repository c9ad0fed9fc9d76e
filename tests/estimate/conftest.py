from pathlib import Path

import cv2
import numpy as np
import pytest

from pastel_core.artifacts.models import SceneKind, SceneSource
from pastel_core.scenes.dycheck import load_dycheck

ICL = Path(__file__).resolve().parents[1] / "data" / "rgbd" / "icl"


@pytest.fixture(scope="session")
def demo_train(tmp_path_factory):
    """The ``demo`` scene's 48 training frames at 1x (160x120) with their ground truth."""
    from pastel_core.synth.generate import generate_scene

    root = tmp_path_factory.mktemp("demo") / "demo"
    generate_scene(root, "demo", seed=0)
    source = SceneSource(kind=SceneKind.DYCHECK, name="demo", root=str(root), fingerprint="0" * 64, num_files=0,
                         total_bytes=0)
    train = load_dycheck(source, 1, ("train",)).splits["train"]
    n = len(train.item_ids)
    return {
        "root": root,
        "rgb": np.stack([train.rgb(i) for i in range(n)]),
        "depth": np.stack([train.depth_m(i) for i in range(n)]),
        "mask": np.stack([train.dynamic_mask(i) for i in range(n)]),
        "K": train.intrinsics[:n], "cam_from_world": train.cam_from_world[:n],
    }


@pytest.fixture(scope="session")
def icl():
    """ICL-NUIM's five frames: RGB, metric depth, K, and the true cam_from_world (from the world-from-camera
    matrices of trajectory.log)."""
    rgb = np.stack([cv2.imread(str(ICL / "color" / f"{i:05d}.jpg"))[..., ::-1] for i in range(5)])
    depth = np.stack([cv2.imread(str(ICL / "depth" / f"{i:05d}.png"), cv2.IMREAD_UNCHANGED) for i in range(5)])
    lines = (ICL / "trajectory.log").read_text().split("\n")
    world_from_cam = [np.array([[float(x) for x in lines[5 * k + 1 + r].split()] for r in range(4)])
                      for k in range(5)]
    K = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])
    return (np.ascontiguousarray(rgb), depth.astype(np.float32) / 1000.0, np.repeat(K[None], 5, 0),
            np.stack([np.linalg.inv(m) for m in world_from_cam]))
