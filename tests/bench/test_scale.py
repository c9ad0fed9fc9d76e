"""``pastel bench scale`` and ``pastel bench gpu``: the step profile, the cost model, the ladder's scenes and the
per-stage peak memory they read (the ladder itself is ``pastel bench scale``: an hour on 2 cores)."""

import numpy as np
import pytest
import torch

from bench.scale import _replicated, cost_model, ladder_scene, project
from bench.step_profile import PHASES, profile_steps
from pastel_core.fit.config import FitConfig
from pastel_core.fit.stage import fit_stage
from pastel_core.gaussians.checkpoint import load_checkpoint
from tasks.slots import peak_rss_bytes, stage_body, stage_times

FIT = FitConfig(steps=24, densify_from=8, densify_every=8, densify_until=20)


@pytest.mark.e2e  # three fits of the tiny scene, one of them profiled: 21 s on 2 cores
def test_the_step_profile_splits_the_real_loop_and_changes_nothing(tiny_expanded):
    scene, cloud, store = tiny_expanded.scene, tiny_expanded.expanded.static_cloud, tiny_expanded.store
    plain = fit_stage(scene, cloud, FIT, store)
    with profile_steps() as prof:
        profiled = fit_stage(scene, cloud, FIT, store)
    a, b = load_checkpoint(plain.checkpoint, store).arrays(), load_checkpoint(profiled.checkpoint, store).arrays()
    assert all(np.array_equal(a[k], b[k]) for k in a)  # the wrappers only read the clock
    (name,) = prof.loops
    loop = prof.loops[name].as_json()
    assert name == "fit" and loop["steps"] == FIT.steps
    # every phase of a CPU fit with densification takes time, and none is counted twice: what is left over for
    # "other" is positive and the phases add up to the loop
    assert all(loop["ms_per_step"][p] > 0 for p in PHASES), loop
    assert sum(loop["share"].values()) == pytest.approx(1.0)
    assert 0 < loop["outside_rasterization_share"] < 1
    # the patches are gone afterwards
    with profile_steps() as idle:
        pass
    fit_stage(scene, cloud, FIT.model_copy(update={"steps": 4}), store)
    assert idle.loops == {}


def test_the_stage_body_records_the_peak_memory_of_its_own_work():
    with stage_times(None) as times:
        with stage_body():
            block = np.ones(300 * 2**20 // 8)  # 300 MiB, written
            del block
        with stage_body():
            pass
    big, small = times.peak_rss
    assert big - small > 250 * 2**20  # the second body's peak was reset: it does not see the first's block
    assert small <= peak_rss_bytes() and times.peak_rss_gib() == big / 2**30


def test_the_cost_model_recovers_a_known_power_law():
    rows = []
    for factor, frames in ((4, 48), (2, 48), (1, 48), (1, 200)):
        width, height = 360 // factor, 480 // factor
        seconds = 2e-3 * (width * height) ** 0.8 * frames ** 1.1
        rows.append({"status": "completed", "width": width, "height": height, "frames": frames,
                     "gaussians": {"refine": 40_000},
                     "stages": {"expand": {"compute_seconds": seconds}, "fit": {"compute_seconds": 1.0}}})
    by_count = [{"gaussians": n, "seconds_per_step": 0.05 + 4e-7 * n, "width": 360, "height": 480}
                for n in (40_000, 100_000, 500_000)]
    model = cost_model(rows, by_count)
    expand = model["stages"]["expand"]
    assert expand["alpha_pixels"] == pytest.approx(0.8) and expand["beta_frames"] == pytest.approx(1.1)
    assert model["step"]["seconds_per_gaussian"] == pytest.approx(4e-7)
    out = project(model, rows)
    # 400 frames: the expand stage's power law at twice the frames; the paper preset's loops at its 500k budget
    assert out["other_stages_seconds"] == pytest.approx(2e-3 * (360 * 480) ** 0.8 * 400 ** 1.1)
    paper = out["paper"]
    loops_high = 9000 * (0.05 + 4e-7 * 500_000)
    assert paper["cpu_total_minutes"]["high"] == pytest.approx((out["other_stages_seconds"] + loops_high) / 60)
    assert paper["cpu_total_minutes"]["low"] < paper["cpu_total_minutes"]["high"]
    assert out["default"]["steps"] < paper["steps"]


def test_the_ladder_scene_has_the_asked_size_and_frames(tmp_path):
    from pastel_core.scenes.dycheck import open_dycheck

    root = ladder_scene(tmp_path, 4, 6)
    scene = open_dycheck(root, 1, ("train",))
    train = scene.splits["train"]
    assert (train.width, train.height) == (90, 120) and len(train.item_ids) == 6
    assert ladder_scene(tmp_path, 4, 6) == root  # generated once


def test_replicated_scenes_grow_only_their_static_gaussians(tiny_expanded):
    scene, cloud, store = tiny_expanded.scene, tiny_expanded.expanded.static_cloud, tiny_expanded.store
    model = load_checkpoint(fit_stage(scene, cloud, FIT.model_copy(update={"steps": 2}), store).checkpoint, store)
    total = len(model.static) + len(model.dynamic)
    grown = _replicated(model, total + 500)
    assert len(grown.static) == len(model.static) + 500 and len(grown.dynamic) == len(model.dynamic)
    assert torch.equal(grown.static.means[:len(model.static)], model.static.means.detach())


def test_bench_gpu_says_plainly_that_it_measured_nothing_without_cuda(tmp_path):
    if torch.cuda.is_available():  # pragma: no cover - CI has no GPU
        pytest.skip("a CUDA device is present: scripts/gpu-check runs the real benchmark")
    from bench.gpu import bench_gpu

    out = bench_gpu(tmp_path, reconstruct=lambda **_: pytest.fail("must not run without CUDA"))
    assert out["cuda"] is False and "no CUDA device" in out["error"]
