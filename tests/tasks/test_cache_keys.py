"""Cache keys tell machines apart and keep what does not change a result out. The Gaussian stages:
``device="auto"`` on a CPU worker and on a GPU worker are different computations (fused kernels against
gsplat), so they get different keys; model folders count by content, not path; LPIPS's availability and the
libraries a stage keeps results of count; settings that only bound memory and documentation edits do not."""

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


def test_how_a_stage_computes_is_not_in_its_key_and_what_it_computes_is():
    from pastel_core.expand.stage import ExpandConfig
    from pastel_core.panorama.stage import PanoramaConfig
    from pastel_core.prior.stage import PriorConfig

    base = key("panorama", cfg=PanoramaConfig())
    assert key("panorama", cfg=PanoramaConfig(chunk_points=20_000)) == base  # same panorama bit for bit
    assert key("panorama", cfg=PanoramaConfig(width_px=512)) != base
    assert key("expand", cfg=ExpandConfig(preview_fps=24)) == key("expand", cfg=ExpandConfig())
    assert key("prior", cfg=PriorConfig(preview_fps=24)) == key("prior", cfg=PriorConfig())
    # chunk_frames changes the merged cloud (tests/expand/test_points.py): it stays in the key
    assert key("expand", cfg=ExpandConfig(chunk_frames=4)) != key("expand", cfg=ExpandConfig())


def test_model_folders_are_keyed_by_content_not_by_path(tmp_path):
    import shutil

    from pastel_core.estimate.config import EstimateConfig

    model = tmp_path / "depth-model"
    model.mkdir()
    (model / "config.json").write_text('{"model_type": "dpt"}')
    (model / "model.safetensors").write_bytes(b"\x00" * 4096)
    moved = tmp_path / "elsewhere" / "depth-model"
    shutil.copytree(model, moved)

    def estimate(folder):
        return key("estimate", cfg=EstimateConfig(depth="learned", depth_model_dir=folder))

    first = estimate(model)
    assert estimate(moved) == first  # the same files at another path
    (moved / "model.safetensors").write_bytes(b"\x01" + b"\x00" * 4095)
    assert estimate(moved) != first  # other weights
    assert estimate(tmp_path / "nothing-here") != first
    assert key("estimate", cfg=EstimateConfig()) == key("estimate", cfg=EstimateConfig(depth_model_dir=model))


def test_lpips_availability_is_in_the_evaluate_key(tmp_path):
    from pastel_core.evaluate.stage import EvaluateConfig

    alexnet, linear = tmp_path / "alexnet.pth", tmp_path / "alex.pth"
    missing = key("evaluate", cfg=EvaluateConfig(lpips_alexnet=alexnet, lpips_linear=linear))
    alexnet.write_bytes(b"backbone")
    linear.write_bytes(b"heads")
    present = key("evaluate", cfg=EvaluateConfig(lpips_alexnet=alexnet, lpips_linear=linear))
    assert present != missing  # weights installed since: LPIPS is scored on the next run


def test_the_libraries_a_stage_keeps_results_of_are_in_its_key(monkeypatch):
    import tasks.caching as caching

    estimate, expand = key("estimate", x=1), key("expand", x=1)
    real = caching.version
    monkeypatch.setattr(caching, "version", lambda name: "99.0" if name == "pycolmap" else real(name))
    assert key("estimate", x=1) != estimate and key("expand", x=1) == expand
    assert caching.library_versions("estimate").startswith("pycolmap=99.0,opencv-python-headless=")


def test_documentation_edits_keep_the_code_version_and_code_edits_change_it():
    from pastel_core.stages import code_of

    original = b'"""A module."""\n\ndef f(x):\n    """Add one."""\n    return x + 1  # the step\n'
    reworded = b'"""A module, described better."""\n\n\ndef f(x):\n    # one more\n    return x + 1\n'
    changed = b'"""A module."""\n\ndef f(x):\n    """Add one."""\n    return x + 2  # the step\n'
    assert code_of(original) == code_of(reworded)
    assert code_of(original) != code_of(changed)
    only_a_docstring = b'def f():\n    """Nothing else."""\n'
    assert code_of(only_a_docstring) == code_of(b"def f():\n    pass\n")


def test_code_versions_computed_in_four_threads_at_once():
    """A dataset job on the thread runner computes several scenes' cache keys at once. CPython 3.11's parser
    is not safe in two threads at once: with the garbage collector running finalisers mid-parse (as it does in
    a job), unguarded parses of the project's sources in four threads raised "SystemError: AST constructor
    recursion depth mismatch" in the first round; ``code_of`` makes them take turns."""
    import gc
    import sys
    import threading
    from pathlib import Path

    import pastel_core
    from pastel_core.stages import code_of

    class Finalised:  # cyclic garbage whose finaliser runs Python code, so the collector lets threads switch
        def __init__(self):
            self.me = self

        def __del__(self):
            sum(range(50))

    sources = [p.read_bytes() for p in sorted(Path(pastel_core.__file__).parent.rglob("*.py"))]
    expected = [code_of(s) for s in sources]
    failures = []

    def parse_all():
        try:
            for source, code in zip(sources, expected, strict=True):
                for _ in range(200):
                    Finalised()
                assert code_of(source) == code
        except Exception as error:  # noqa: BLE001 - collected and asserted below
            failures.append(repr(error))

    interval, thresholds = sys.getswitchinterval(), gc.get_threshold()
    sys.setswitchinterval(1e-6)
    gc.set_threshold(50, 5, 5)
    try:
        threads = [threading.Thread(target=parse_all) for _ in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        sys.setswitchinterval(interval)
        gc.set_threshold(*thresholds)
    assert failures == []


def test_one_stage_under_two_rasterizers_on_one_store_is_two_computations(tiny_expanded, tmp_path, prefect_harness):
    """The fit on one store with the fused kernels (what ``auto`` is on a CPU) and with the torch reference
    (standing in for gsplat, what ``auto`` is on a GPU): the second is computed, not taken from the first;
    the first setting again is a cache hit."""
    import shutil

    from prefect import flow

    from pastel_core.fileio.store import StoreSpec
    from tasks.caching import bind_to_store
    from tasks.fit import fit

    store = StoreSpec(root=tmp_path / "store")
    shutil.copytree(tiny_expanded.store.root, store.root)

    @flow
    def fits() -> list[str]:
        bound = bind_to_store(fit, "fit", store)
        states = [bound(tiny_expanded.scene, tiny_expanded.expanded.static_cloud,
                        FitConfig(steps=12, densify_from=4, densify_until=8, densify_every=4, max_gaussians=2000,
                                  max_dynamic_init=200, device="cpu", backend=backend), store, return_state=True)
                  for backend in ("fused", "torch", "fused")]
        return [state.name for state in states]

    assert fits() == ["Completed", "Completed", "Cached"]
