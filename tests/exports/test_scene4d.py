"""scene4d.npz: what docs/artifacts.md says it holds, and its NumPy snippet (run from the page itself)
places every Gaussian where the model's own ``at_time`` does, at frames and between the bases' values."""

import re
from pathlib import Path

import numpy as np
import pytest
import torch

from pastel_core.exports.scene4d import SCHEMA, encode_scene4d
from pastel_core.gaussians.model import GaussianScene, GaussianSet
from pastel_core.gaussians.motion import MotionBases
from pastel_core.geometry.se3 import rot6d_to_rotmat

DOCS = Path(__file__).parents[2] / "docs" / "artifacts.md"


def random_scene(num_static=7, num_dynamic=11, num_bases=3, num_frames=5, seed=0) -> GaussianScene:
    g = torch.Generator().manual_seed(seed)
    r = lambda *shape: torch.randn(*shape, generator=g)  # noqa: E731

    def gset(n):
        return GaussianSet(r(n, 3), r(n, 4), r(n, 3) * 0.3 - 2, r(n), r(n, 3))

    bases = MotionBases(num_bases, num_frames, canonical_t=2, translations=r(num_bases, num_frames, 3),
                        rotations=rot6d_to_rotmat(r(num_bases, num_frames, 6)))
    return GaussianScene(gset(num_static), gset(num_dynamic), r(num_dynamic, num_bases) * 2, bases)


def docs_snippet() -> str:
    page = DOCS.read_text()
    section = page[page.index("## scene4d.npz"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_documented_snippet_moves_the_gaussians_as_the_model_does(tmp_path):
    model = random_scene()
    path = tmp_path / "scene4d.npz"
    path.write_bytes(encode_scene4d(model, (0, 2, 4, 6, 8)))
    snippet = docs_snippet()
    assert len(snippet.strip().splitlines()) <= 20
    namespace: dict = {}
    exec(compile(snippet, str(DOCS), "exec"), namespace)  # noqa: S102  (the page's own code)
    for t in range(model.num_frames):
        expected = model.at_time(t).means.detach().numpy()
        np.testing.assert_allclose(namespace["positions_at"](path, t), expected, atol=2e-5)
    moved = namespace["positions_at"](path, 4)[7:]
    assert np.abs(moved - model.dynamic.means.detach().numpy()).max() > 0.1  # the motion is not the identity


def test_the_arrays_are_what_the_schema_says(tmp_path):
    model = random_scene()
    path = tmp_path / "scene4d.npz"
    path.write_bytes(encode_scene4d(model, (0, 2, 4, 6, 8)))
    sizes = {"Ns": 7, "Nd": 11, "K": 3, "T": 5}
    with np.load(path, allow_pickle=False) as data:
        assert set(data.files) == set(SCHEMA)
        for name, (kind, _) in SCHEMA.items():
            words = kind.split(" ", 1)
            if words[0] in ("str", "int"):
                assert data[name].shape == ()
                continue
            shape = tuple(sizes.get(d, None) or int(d) for d in words[1].strip("[]").split(", "))
            assert data[name].dtype == np.dtype(words[0]) and data[name].shape == shape, name
        assert str(data["format"]) == "pastel-scene4d" and int(data["canonical_frame"]) == 2
        np.testing.assert_array_equal(data["frame_times"], [0, 2, 4, 6, 8])
        np.testing.assert_allclose(data["motion_weights"].sum(1), 1, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(data["dynamic_quats_wxyz"], axis=1), 1, atol=1e-6)
        for which in ("static", "dynamic"):
            assert (data[f"{which}_opacities"] > 0).all() and (data[f"{which}_opacities"] < 1).all()
            g = model.at_time(0)
            n = 7 if which == "static" else 11
            sl = slice(0, 7) if which == "static" else slice(7, 18)
            np.testing.assert_allclose(data[f"{which}_scales"], g.scales[sl].detach().numpy(), rtol=1e-6)
            np.testing.assert_allclose(data[f"{which}_colors"], g.colors[sl].detach().numpy(), rtol=1e-6)
            assert len(data[f"{which}_colors"]) == n


def test_frame_times_must_match_the_frames():
    with pytest.raises(ValueError, match="4 frame times for a scene of 5 frames"):
        encode_scene4d(random_scene(), (0, 1, 2, 3))
