"""The whole pipeline on every synthetic scene shape: a room seen from near
one wall (seed 4: no frame has a point R behind the spherical centre's depth,
so R must be relaxed), a table-top against a wall, and an orbit. One dataset
job at the smoke preset; the arc shape is the session's tiny scene, run
elsewhere."""

import json
import math

import pytest

from pastel_core.synth.generate import generate_scene
from tests.helpers.cli import pastel

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1200)]

SCENES = {"room-seed4": ("room", 4), "tabletop-seed0": ("tabletop", 0), "orbit-seed0": ("orbit", 0)}


@pytest.fixture(scope="module")
def shapes_job(tmp_path_factory):
    root = tmp_path_factory.mktemp("shapes")
    for name, (shape, seed) in SCENES.items():
        generate_scene(root / "scenes" / name, "tiny", seed, shape=shape)
    result = pastel("dataset", root / "scenes", "--out", root / "out", "--work", root / "work", "--preset", "smoke",
                    "--no-progress", timeout=1100)
    return root / "out", result


def test_every_shape_runs_through_every_stage(shapes_job):
    out, result = shapes_job
    summary = json.loads((out / "summary.json").read_text())
    status = {s["scene"]: (s["status"], s.get("error")) for s in summary["scenes"]}
    assert status == {name: ("completed", None) for name in SCENES}, result.stderr[-3000:]
    assert result.returncode == 0
    for scene in summary["scenes"]:
        assert math.isfinite(scene["metrics"]["beyond_psnr_unseen"]), scene["scene"]
        plan = json.loads((out / scene["scene"] / "stages" / "trajectory.json").read_text())
        assert len(plan["trajectories"]) == 8


def test_the_room_records_the_relaxed_radius_in_its_manifest_and_report(shapes_job):
    out, _ = shapes_job
    pano = json.loads((out / "room-seed4" / "stages" / "panorama.json").read_text())
    assert pano["omega"] == "depth"
    assert pano["omega_radius_m"] is None or pano["omega_radius_m"] < pano["search_radius_m"]
    assert pano["omega_relaxed"].startswith("0 of 12 frames") and pano["omega_frames"] >= 1
    page = (out / "room-seed4" / "report.html").read_text()
    assert "Omega_R" in page and "relaxed" in page
    for name in ("tabletop-seed0", "orbit-seed0"):
        other = json.loads((out / name / "stages" / "panorama.json").read_text())
        if other["omega_relaxed"] is None:
            assert other["omega_radius_m"] == other["search_radius_m"]
