"""The fit stage on the tiny scene: it learns the input frames, it is
deterministic on CPU, and its checkpoint reads back."""

import numpy as np
import pytest
import torch

from pastel_core.fit.stage import FitConfig, fit_stage
from pastel_core.gaussians.checkpoint import load_checkpoint


def test_fit_learns_the_frames_deterministically(tiny_expanded):
    scene, cloud, store = tiny_expanded.scene, tiny_expanded.expanded.static_cloud, tiny_expanded.store
    cfg = FitConfig(steps=150, densify_from=40, densify_every=50, densify_until=120)  # at steps 49 and 99
    calls = []
    first = fit_stage(scene, cloud, cfg, store, progress=lambda done, total, terms: calls.append(done))
    second = fit_stage(scene, cloud, cfg, store)
    assert calls[-1] == 150 and len(calls) == 150
    stats = first.stats
    assert stats.final_train_psnr > stats.initial_train_psnr + 5, stats
    assert stats.num_dynamic > 0 and stats.num_static > 0 and len(stats.densify_events) == 2
    a, b = load_checkpoint(first.checkpoint, store).arrays(), load_checkpoint(second.checkpoint, store).arrays()
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)  # deterministic on CPU
    assert store.get_bytes(first.figures["loss_curve"])[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_fit_runs_on_cuda(tiny_expanded):  # pragma: no cover - no GPU in CI
    scene, cloud, store = tiny_expanded.scene, tiny_expanded.expanded.static_cloud, tiny_expanded.store
    cfg = FitConfig(steps=100, densify_from=40, densify_every=50, device="cuda")
    stats = fit_stage(scene, cloud, cfg, store).stats
    assert stats.final_train_psnr > stats.initial_train_psnr + 3


def test_the_initial_scene_fits_the_gaussian_budget(tiny_expanded):
    """A static cloud larger than the budget is thinned at initialisation; the dynamic Gaussians are kept."""
    scene, cloud, store = tiny_expanded.scene, tiny_expanded.expanded.static_cloud, tiny_expanded.store
    full = fit_stage(scene, cloud, FitConfig(steps=1), store).stats
    assert full.num_static == cloud.num_points  # within the default budget: the whole cloud
    budget = full.num_dynamic + cloud.num_points // 4
    thinned = fit_stage(scene, cloud, FitConfig(steps=1, max_gaussians=budget), store).stats
    assert thinned.num_dynamic == full.num_dynamic
    assert budget / 1.5 < thinned.num_static + thinned.num_dynamic <= budget
    # a quarter of the points, each standing for a larger patch: still a picture of the scene, a little blurred
    assert thinned.initial_train_psnr > full.initial_train_psnr - 3.0, (thinned, full)
