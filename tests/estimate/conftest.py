import numpy as np
import pytest

from pastel_core.artifacts.models import SceneKind, SceneSource
from pastel_core.scenes.dycheck import load_dycheck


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
