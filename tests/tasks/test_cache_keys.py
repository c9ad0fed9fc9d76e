"""The Gaussian stages' cache keys tell machines apart: ``device="auto"`` on a CPU worker and on a GPU
worker are different computations (fused kernels against gsplat), so they get different keys."""

import torch

from pastel_core.fit.config import FitConfig
from pastel_core.gaussians.model import compute_target
from pastel_core.render.stage import RenderConfig
from tasks.caching import stage_cache_policy


def key(stage: str, **inputs) -> str:
    return stage_cache_policy(stage).compute_key(None, inputs, {})


def test_auto_on_a_cpu_and_on_a_gpu_worker_are_different_keys(monkeypatch):
    cpu = key("fit", cfg=FitConfig(device="auto"), store=None)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    gpu = key("fit", cfg=FitConfig(device="auto"), store=None)
    assert cpu != gpu
    assert compute_target("auto").startswith("cuda:")
    assert key("render", cfg=RenderConfig(), store=None) != key("render", cfg=RenderConfig(device="cpu"), store=None)


def test_the_refinement_keys_the_fits_device_and_a_backend_choice_counts(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert key("fit", cfg=FitConfig(backend="torch")) != key("fit", cfg=FitConfig(backend="fused"))
    cpu = key("refine", fit_cfg=FitConfig())
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert key("refine", fit_cfg=FitConfig()) != cpu  # the refinement runs on the fit's device and rasterizer


def test_the_key_names_the_device_the_rasterizer_and_the_versions(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    target = compute_target("auto")
    assert target.startswith("cpu:fused:") and f"torch={torch.__version__}" in target and "gsplat=" in target
    light = key("panorama", x=1)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert key("panorama", x=1) == light  # a stage that never touches the GPU: one key everywhere
