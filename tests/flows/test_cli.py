"""The ``pastel`` CLI as a user runs it, in subprocesses."""

import json
import shutil

import pytest

from tests.helpers.cli import ROOT, pastel


def test_inspect_scene_json(windmill_meta):
    result = pastel("inspect", windmill_meta, "--json")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["kind"] == "scene"
    assert payload["splits"]["train"]["num_frames"] == 277
    assert payload["splits"]["val"]["num_frames"] == 419


def test_bad_path_is_one_clear_line(tmp_path):
    result = pastel("inspect", tmp_path / "nope")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "nope" in result.stderr and "does not exist" in result.stderr


def test_run_twice_on_a_copied_store_then_inspect(tiny_scene, tiny_cli_run, tmp_path):
    """Embedded server, Prefect home under the work folder, nothing in $HOME. The second run repeats the first
    from its OUT/params.yaml alone (no preset), on the first run's store copied elsewhere (another machine, a
    renamed volume): every stage is cached, although Prefect's records name their results by the old absolute
    path. (It keeps the first run's work folder: cache records live in the store, not in Prefect's database,
    and a migrated database spares the test Prefect's first start.)"""
    root, home, work = tiny_cli_run["root"], tiny_cli_run["home"], tiny_cli_run["work"]
    assert "| pastel |" in tiny_cli_run["stdout"]  # the metric table
    page = root / "a" / "report.html"
    assert tiny_cli_run["stdout"].strip().splitlines()[-2:] == [
        f"report: {page}", f"4D viewer: pastel view {root / 'a'}  (or open {page.resolve().as_uri()}#viewer)"]
    assert (work / "prefect" / "prefect.db").exists()
    assert (work / "store" / "prefect" / "results").is_dir()
    assert not any(home.iterdir()), sorted(home.rglob("*"))
    store, out = tmp_path / "elsewhere" / "store", tmp_path / "b"
    shutil.copytree(work / "store", store)
    result = pastel("run", tiny_scene, "--out", out, "--config", root / "a" / "params.yaml", "--store", store,
                    "--no-progress", "--json", env_extra=tiny_cli_run["env"], cwd=root)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert json.loads(result.stdout) == report  # --json: the report alone on stdout
    assert [s["cache_hit"] for s in report["stages"]] == [True] * 10
    assert (out / "params.yaml").read_text() == (root / "a" / "params.yaml").read_text()
    assert (out / report["exports"]["transforms"]).is_file()  # written by every run, cached or not
    assert (out / report["exports"]["colmap"] / "cameras.bin").is_file()
    for record in (store / "prefect" / "cache-keys").iterdir():  # every record now names this store's result
        key = json.loads(record.read_text()).get("storage_key")
        assert key is None or key.startswith(str(store.resolve())), key
    result = pastel("inspect", out, "--json", cwd=root)
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["kind"] == "run"
    assert payload["manifests"]["ingest"]["stats"]["num_train"] > 0
    assert payload["manifests"]["evaluate"]["protocol"] == "dycheck"


def test_help_lists_every_parameter_and_bad_overrides_are_one_line(tiny_scene, tmp_path, capsys):
    from flows.cli import main

    with pytest.raises(SystemExit) as done:  # argparse's help, in this process
        main(["run", "--help"])
    out = capsys.readouterr().out
    assert done.value.code == 0
    assert "refine.unreliable_ssim=0.3" in out and "epsilon: SSIM below this is unreliable" in out
    result = pastel("run", tiny_scene, "--out", tmp_path / "o", "--work", tmp_path / "w", "--set", "refine.nope=1")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0, result.stderr
    assert "unknown key 'refine.nope'" in result.stderr and "log: " in result.stderr
    result = pastel("run", tiny_scene, "--out", tmp_path / "o", "--work", tmp_path / "w", "--preset", "fast")
    assert result.returncode == 2 and "unknown preset 'fast'" in result.stderr


@pytest.mark.e2e
def test_run_on_the_real_cockatoo_video_estimates_everything(tmp_path):
    """The casual-video path end to end: no poses, intrinsics, depth or masks come with the video."""
    video = ROOT / "tests" / "data" / "video" / "cockatoo.mp4"
    small = ("--set", "ingest.casual.frame_step=20", "--set", "ingest.casual.max_side_px=160")
    # SfM cannot place the clip, and at 160x90 no frame pairs share enough SIFT matches to show that the
    # camera only turns (SIFT's features differ between CPUs: where a few pairs do, their parallax is above
    # the limit): the rotation-only fallback is refused, with the way out
    refused = pastel("run", video, "--out", tmp_path / "refused", "--work", tmp_path / "w0", "--preset", "smoke",
                     *small, "--no-progress", cwd=tmp_path)
    assert refused.returncode != 0, refused.stderr[-2000:]
    assert "parallax cannot be measured" in refused.stderr or "does not only turn" in refused.stderr
    assert "estimate.rotation_max_parallax=1" in refused.stderr
    result = pastel("run", video, "--out", tmp_path / "out", "--work", tmp_path / "w", "--preset", "smoke",
                     *small, "--set", "estimate.rotation_max_parallax=1", "--no-progress", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert [s["status"] for s in report["stages"]] == ["completed"] * 10
    estimated = json.loads((tmp_path / "out" / "stages" / "estimate.json").read_text())["estimated"]
    assert set(estimated) == {"poses", "intrinsics", "depth", "dynamic_mask"}
    assert (tmp_path / "out" / "figures" / "trajectory-panorama.png").stat().st_size > 1000
    # a video has no views to score: frames 4 and 12 of the 14 (video frames 80 and 240) are held out
    scene = json.loads((tmp_path / "out" / "stages" / "estimate.json").read_text())
    assert scene["splits"]["holdout"]["item_ids"] == ["00080", "00240"]
    assert len(scene["splits"]["train"]["item_ids"]) == 12 and "00080" not in scene["splits"]["train"]["item_ids"]
    scores = json.loads((tmp_path / "out" / "stages" / "evaluate.json").read_text())
    assert scores["protocol"] == "holdout" and {s["split"] for s in scores["splits"]} == {"holdout"}
    pastel_scores = next(s for s in scores["splits"] if s["method"] == "pastel")
    assert [f["item_id"] for f in pastel_scores["frames"]] == ["00080", "00240"]
    assert 8 < report["metrics"]["holdout_psnr"] < 50 and report["metrics"]["holdout_psnr_static"] is not None
    # SfM registers no frame 1 s apart: the rotation-only cameras leave a residual flow of half the frame
    assert report["camera_check"]["trusted"] is False and report["camera_check"]["relative"] > 0.1
    assert "cameras NOT TRUSTED: residual flow" in result.stderr
    exported = json.loads((tmp_path / "out" / "exports" / "transforms.json").read_text())
    assert len(exported["train_filenames"]) == 14  # the cameras of every input frame
    page = (tmp_path / "out" / "report.html").read_text()
    assert "interpolation between the input views" in page and "poses: " in page and "trajectory-0.mp4" in page
    assert "camera check" in page and "NOT TRUSTED" in page
