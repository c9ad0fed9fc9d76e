"""The report's 4D viewer in headless Chromium (software WebGL): it decodes what the page wrote, renders
what the render stage renders, moves with time, lands on every camera, and falls back without WebGL.

The quantisation itself, without a browser: ``test_viewer_data.py``."""

import base64
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from scipy.ndimage import binary_dilation

from pastel_core.artifacts.gaussians import BACKGROUND_KEY, RenderArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.evaluate.metrics import psnr
from pastel_core.gaussians.background import PanoramaBackground
from pastel_core.gaussians.checkpoint import load_checkpoint
from pastel_core.render.stage import render_view
from pastel_core.report.load import load_run
from pastel_core.report.viewer import dequantise, scene_from_arrays
from tests.report.browser import opened, playwright_session, unavailable

pytestmark = pytest.mark.skipif(unavailable() is not None, reason=str(unavailable()))

#: What "agrees with the render stage" means (docs/reports.md): the GPU's blending differs from the CPU
#: compositor only by its stop at T < 1e-4, float rounding and the frame buffer's precision.
MIN_PSNR_DB = 25.0


@pytest.fixture(scope="module")
def session():
    with playwright_session() as p:
        yield p


@pytest.fixture(scope="module")
def viewer(session, tiny_cli_run):
    """The tiny run's page, open, the viewer at the size of the cameras (1 canvas pixel per image pixel)."""
    with opened(session, tiny_cli_run["out"] / "report.html") as (page, problems):
        page.wait_for_function("document.getElementById('viewer').dataset.state === 'ready'", timeout=30_000)
        page.evaluate("pastelViewer.setScale(1); pastelViewer.setOverlays(false)")
        yield page, problems


@pytest.fixture(scope="module")
def run(tiny_cli_run):
    folder = load_run(tiny_cli_run["out"])
    return folder, load_checkpoint(folder.manifest("render", RenderArtifact).motion, folder.store)


def _payload(run_dir: Path) -> tuple[dict, bytes]:
    text = (run_dir / "report_files" / "viewer-data.js").read_text()
    found = re.fullmatch(r'window\.PASTEL_VIEWER = (\{.*\});\n', text, re.S)
    data = json.loads(found[1])
    return data["meta"], base64.b64decode(data["buffer"])


def _canvas(page) -> np.ndarray:
    png = page.evaluate("pastelViewer.render(); document.getElementById('viewer-canvas').toDataURL('image/png')")
    with Image.open(io.BytesIO(base64.b64decode(png.split(",", 1)[1]))) as image:
        return np.asarray(image.convert("RGB"))


def _camera(entry: dict) -> tuple[torch.Tensor, torch.Tensor]:
    fx, fy, cx, cy = entry["K"]
    return (torch.tensor(entry["cam_from_world"], dtype=torch.float32).reshape(4, 4),
            torch.tensor([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=torch.float32))


def test_the_viewer_decodes_what_the_page_wrote(viewer, tiny_cli_run):
    page, problems = viewer
    meta, buffer = _payload(tiny_cli_run["out"])
    expected = dequantise(meta, buffer)
    decoded = page.evaluate("""() => { const d = pastelViewer.decoded(), f = (s) => Object.fromEntries(
        ['means', 'scales', 'quats', 'colors', 'opacities'].map(k => [k, Array.from(s[k])]));
        return {static: f(d.static), dynamic: f(d.dynamic), weights: Array.from(d.weights)}; }""")
    for prefix in ("static", "dynamic"):
        for js, py in (("means", "means"), ("scales", "scales"), ("quats", "quats_wxyz"), ("colors", "colors"),
                       ("opacities", "opacities")):
            want = expected[f"{prefix}_{py}"].reshape(-1)
            np.testing.assert_allclose(decoded[prefix][js], want, rtol=2e-6, atol=1e-7, err_msg=f"{prefix} {js}")
    np.testing.assert_allclose(decoded["weights"], expected["motion_weights"].reshape(-1), rtol=2e-6, atol=1e-7)
    assert not problems, problems


def test_dynamic_gaussians_move_as_the_model_moves_them(viewer, tiny_cli_run):
    """At whole and fractional frames: the JavaScript motion against GaussianScene.at_time of the decoded scene."""
    page, _ = viewer
    meta, buffer = _payload(tiny_cli_run["out"])
    model = scene_from_arrays(dequantise(meta, buffer), meta["canonical_frame"])
    for frame in (0.0, 3.0, 4.25, meta["counts"]["frames"] - 1.0):
        got = np.asarray(page.evaluate(f"pastelViewer.positions({frame})")).reshape(-1, 3)
        with torch.no_grad():
            want = model.at_time(frame).means.numpy()
        scale = np.abs(want).max()
        np.testing.assert_allclose(got, want, atol=1e-5 * scale, err_msg=f"frame {frame}")


def test_the_viewer_renders_what_the_render_stage_renders(viewer, run):
    """An input camera against ``render_view`` of the stored scene (the render stage's function), and every
    evaluation view against the render stage's own images of it: over the panorama background, and (the
    first view) alone."""
    page, problems = viewer
    folder, model = run
    meta = page.evaluate("PASTEL_VIEWER.meta")
    train = folder.scene.splits["train"]
    scores = {}
    page.evaluate("pastelViewer.setBackground(false)")
    for i in (0, train.num_frames // 2, train.num_frames - 1):
        page.evaluate(f"pastelViewer.input({i})")
        cam, K = _camera(meta["inputs"][i])
        with torch.no_grad():
            want = render_view(model, i, cam, K, train.width, train.height, None)
        scores[f"input {i}"] = psnr(_canvas(page), want)
    page.evaluate("pastelViewer.setBackground(true)")
    rendered = folder.manifest("render", RenderArtifact)
    for k, view in enumerate(meta["views"]):
        page.evaluate(f"pastelViewer.view({k})")
        want = folder.array(rendered.predictions[BACKGROUND_KEY][view["split"]])[view["index"]]
        scores[f"{view['split']} {view['item']}"] = psnr(_canvas(page), want)
    page.evaluate("pastelViewer.setBackground(false)")
    first = meta["views"][0]
    page.evaluate("pastelViewer.view(0)")
    alone = folder.array(rendered.predictions["refined"][first["split"]])[first["index"]]
    scores[f"{first['split']} {first['item']} alone"] = psnr(_canvas(page), alone)
    page.evaluate("pastelViewer.setBackground(true)")
    print(scores)
    assert meta["views"] and min(scores.values()) >= MIN_PSNR_DB, scores
    assert not problems, problems


def test_the_panorama_background_is_the_render_stages(viewer, run):
    """Looking away from the scene, the viewer shows the background the render stage composites: the same
    panorama pixel for each ray."""
    page, _ = viewer
    folder, model = run
    meta = page.evaluate("PASTEL_VIEWER.meta")
    train = folder.scene.splits["train"]
    cam, K = _camera(meta["inputs"][0])
    away = cam.clone()
    away[:3, :3] = torch.diag(torch.tensor([-1.0, 1.0, -1.0])) @ cam[:3, :3]  # turned 180 degrees about its y axis
    away[:3, 3] = -away[:3, :3] @ (-cam[:3, :3].T @ cam[:3, 3])
    page.evaluate(f"pastelViewer.goTo({away.reshape(-1).tolist()}, {meta['inputs'][0]['K']}, {train.width}, "
                  f"{train.height}, 0)")
    background = PanoramaBackground.from_panorama(folder.manifest("panorama", PanoramaArtifact), folder.store)
    stored = folder.array(folder.manifest("render", RenderArtifact).background)
    assert np.array_equal(stored, background.uint8())  # the render stage stored what it composited over
    want = np.round(background.image(away, K, train.width, train.height).numpy() * 255).astype(np.uint8)
    got = _canvas(page)
    with torch.no_grad():
        clear = model.render(0, away[None], K[None], train.width, train.height).alpha[0].numpy() < 1 / 255
    assert clear.mean() > 0.5  # the view sees mostly background
    same = (np.abs(got.astype(int) - want.astype(int)).max(-1) <= 1)[clear]
    assert same.mean() > 0.99, same.mean()  # the rest: rays on a panorama pixel's edge (float rounding)


def test_time_moves_the_dynamic_object_only(viewer, run):
    """From one camera, the first and the last frame: what changes lies on the moving object (the training
    frames' dynamic masks at both times, grown by the footprint of a splat)."""
    page, _ = viewer
    folder, _model = run
    train = folder.scene.splits["train"]
    masks = folder.array(train.dynamic_mask)
    camera = train.num_frames // 2
    images = []
    for frame in (0, train.num_frames - 1):
        page.evaluate(f"pastelViewer.input({camera})")
        page.locator("#viewer-time").fill(str(frame))  # the slider, as a reader moves it
        assert page.evaluate("pastelViewer.state().frame") == frame
        images.append(_canvas(page).astype(np.float64))
    change = np.abs(images[0] - images[1]).sum(-1)
    assert change.sum() > 0
    moving = binary_dilation(masks[0] | masks[-1], iterations=3)
    inside = change[moving].sum() / change.sum()
    print(f"change inside the dynamic masks: {inside:.1%} (masks: {moving.mean():.1%} of the image)")
    assert inside > 0.9, inside


def test_playback_survives_an_animation_frame_stamped_before_it_started(viewer):
    """``requestAnimationFrame`` passes the start time of the frame, which can precede the click that started
    the playback: the first step must be the trajectory's first, not an index of -1 (which threw and stopped
    the animation on a loaded machine)."""
    page, problems = viewer
    before = len(problems)
    page.evaluate("""() => {
        window.pastelTestRaf = window.requestAnimationFrame;
        window.requestAnimationFrame = (callback) => window.pastelTestRaf((now) => callback(now - 1000));
    }""")
    try:
        page.click("[data-trajectory='0']")
        page.wait_for_timeout(300)
        state = page.evaluate("pastelViewer.state()")
    finally:
        page.evaluate("window.requestAnimationFrame = window.pastelTestRaf; pastelViewer.setFrame(0)")
    assert problems[before:] == []
    first = page.evaluate("PASTEL_VIEWER.meta")["trajectories"][0]["steps"][0]
    assert re.fullmatch(r"trajectory 0(, step 1 of \d+)?", state["at"]), state["at"]
    np.testing.assert_allclose(state["cam_from_world"], first["cam_from_world"], atol=1e-12)


def test_every_camera_button_lands_on_its_camera(viewer):
    page, problems = viewer
    meta = page.evaluate("PASTEL_VIEWER.meta")
    for kind, entries in (("camera", meta["inputs"]), ("view", meta["views"])):
        for i, entry in enumerate(entries):
            page.click(f"[data-{kind}='{i}']")
            page.wait_for_timeout(30)
            state = page.evaluate("pastelViewer.state()")
            np.testing.assert_allclose(state["cam_from_world"], entry["cam_from_world"], atol=1e-12)
            np.testing.assert_allclose(state["K"], entry["K"], atol=1e-9)
            assert state["frame"] == entry["frame"], (kind, i)
    first = meta["trajectories"][0]
    page.click("[data-trajectory='0']")  # it plays: each state is at the step it names
    reached = 1
    for _ in range(100):  # animation frames come late on a loaded machine: look for up to 10 s
        page.wait_for_timeout(100)
        state = page.evaluate("pastelViewer.state()")
        step = re.fullmatch(r"trajectory 0(?:, step (\d+) of \d+)?", state["at"])
        assert step, state["at"]
        np.testing.assert_allclose(state["cam_from_world"],
                                   first["steps"][int(step[1] or 1) - 1]["cam_from_world"], atol=1e-12)
        reached = max(reached, int(step[1] or 1))
        if reached > 2:
            break
    assert reached > 2  # it moved along the trajectory
    page.click("#viewer-play")  # pause
    assert not problems, problems


def test_without_webgl_the_page_shows_still_renders(session, tiny_cli_run):
    with opened(session, tiny_cli_run["out"] / "report.html", args=("--disable-3d-apis",)) as (page, problems):
        found = page.evaluate("""() => ({state: document.getElementById('viewer').dataset.state,
            app: document.getElementById('viewer-app').hidden,
            message: document.getElementById('viewer-message').textContent,
            stills: [...document.querySelectorAll('#viewer-fallback img')].map(
                i => i.complete && i.naturalWidth > 0)})""")
    assert found["state"] == "no-webgl" and found["app"], found
    assert "no WebGL2" in found["message"] and "\n" not in found["message"].strip()
    assert found["stills"] and all(found["stills"]), found
    assert not problems, problems


def test_frame_rate_in_software_webgl(viewer, tiny_cli_run, record_property):
    """Measured, not judged (docs/reports.md has the demo scene's): ms per frame at the display size."""
    page, _ = viewer
    page.evaluate("pastelViewer.setScale(null); pastelViewer.input(0)")
    ms = page.evaluate("pastelViewer.timeFrames(10)")
    state = page.evaluate("pastelViewer.state()")
    record_property("viewer_ms_per_frame", ms)
    print(f"viewer: {ms:.1f} ms per frame at {state['width']}x{state['height']}, "
          f"{page.evaluate('pastelViewer.count')} Gaussians")
    assert np.isfinite(ms) and ms > 0
    page.evaluate("pastelViewer.setScale(1)")
