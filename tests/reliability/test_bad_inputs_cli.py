"""Broken inputs as a user meets them: `pastel run` exits non-zero with one line; in `pastel dataset` every
broken scene is reported with its file and the good one finishes."""

import json
import os
import shutil

import pytest

from tests.helpers.cli import pastel
from tests.reliability.corpus import CASES, TRUNCATED_MP4

SAMPLE = ("png-truncated", "camera-nan-position", "depth-all-zero", "png-symlink-out-of-scene",
          "scene-name-not-utf8", "video-undecodable", "split-disagrees")


def test_pastel_run_on_a_broken_video_is_one_line(tmp_path):
    video = tmp_path / "clip.mp4"
    video.write_bytes(TRUNCATED_MP4)
    result = pastel("run", video, "--out", tmp_path / "out", "--work", tmp_path / "work", "--no-progress")
    assert result.returncode == 1  # a scene that failed, not a usage error
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "clip.mp4" in lines[0] and "cannot open" in lines[0], result.stderr[-2000:]


@pytest.mark.e2e
def test_a_dataset_of_broken_scenes_reports_each_and_finishes_the_good_one(tiny_scene, tmp_path):
    root = tmp_path / "dataset"
    shutil.copytree(tiny_scene, root / "good")
    cases = {c.name: c for c in CASES}
    for name in SAMPLE:
        case = cases[name]
        folder = root / "_staging" / name
        if case.base == "none":
            folder.mkdir(parents=True)
        else:
            shutil.copytree(tiny_scene, folder)
        broken = case.breaker(folder)
        shutil.move(str(broken), str(root / f"{name}{broken.suffix}" if name != "scene-name-not-utf8"
                                     else os.fsdecode(os.fsencode(root) + b"/bad-\xe9")))
    (root / "outside").mkdir()
    (root / "link-out").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    shutil.copytree(tiny_scene, tmp_path / "elsewhere")  # a valid scene, but outside the dataset root
    shutil.rmtree(root / "_staging")
    shutil.rmtree(root / "outside")

    result = pastel("dataset", root, "--out", tmp_path / "out", "--work", tmp_path / "work", "--preset", "smoke",
                     "--no-progress")
    assert result.returncode == 1, result.stderr[-3000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    status = {s["scene"]: (s["status"], s.get("error") or "") for s in summary["scenes"]}
    assert status.pop("good")[0] == "completed", result.stderr[-3000:]
    assert len(status) == len(SAMPLE) + 1 and all(s == "failed" for s, _ in status.values()), status
    assert "symbolic link leaves the dataset root" in status["link-out"][1]
    assert "not valid UTF-8" in status["bad-\\xe9"][1]
    assert "1_00000.png" in status["png-truncated"][1] and "0_00000.npy" in status["depth-all-zero"][1]
    failures = [line for line in result.stderr.splitlines() if line.startswith("pastel: scene ")]
    assert len(failures) == len(SAMPLE) + 1
