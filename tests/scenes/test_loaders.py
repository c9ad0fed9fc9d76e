"""Every loader on scenes written in its exact layout (exported from a generated scene whose
ground truth is known) and on the real videos; and their failure paths."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pastel_core.artifacts.models import SceneKind
from pastel_core.errors import SceneError
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.scenes.casual import CasualConfig
from pastel_core.scenes.kubric import KubricConfig
from pastel_core.scenes.source import describe_scene, detect_kind
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.synth import export

VIDEOS = Path(__file__).resolve().parents[1] / "data" / "video"


@pytest.fixture(scope="module")
def layouts(tiny_scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("layouts")
    return {
        "truth": export.ground_truth(tiny_scene),
        "kubric4d": export.export_kubric(tiny_scene, out / "scn00007"),
        "nsff": export.export_nsff(tiny_scene, out / "nsff"),
        "video": export.export_video(tiny_scene, out / "clip.mkv", lossless=True),
        "images": export.export_images(tiny_scene, out / "frames"),
    }


def _ingest(path, tmp_path, **cfg):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    scene = ingest_stage(describe_scene(path), IngestConfig(factor=1, require_depth=False, **cfg), store)
    return scene, store


@pytest.mark.parametrize("kind", ["kubric4d", "nsff", "video", "images"])
def test_layout_is_detected(layouts, kind):
    assert detect_kind(layouts[kind]) is SceneKind(kind)


def test_kubric_round_trip(layouts, tmp_path):
    scene, store = _ingest(layouts["kubric4d"], tmp_path)
    truth, train = layouts["truth"], scene.splits["train"]
    assert set(train.camera_ids) == {4} and scene.world_up == (0.0, 0.0, 1.0)
    np.testing.assert_allclose(store.get_array(train.cam_from_world), truth["cam_from_world"], atol=1e-6)
    np.testing.assert_allclose(store.get_array(train.intrinsics), truth["intrinsics"], atol=1e-5)
    # ball depth (distance to the centre) came back as z-depth
    np.testing.assert_allclose(store.get_array(train.depth_m), truth["depth_m"], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(store.get_array(train.dynamic_mask), truth["dynamic_mask"])
    val = scene.splits["val"]
    assert 4 not in val.camera_ids and all(t % 6 == 0 for t in val.time_ids)
    assert val.depth_m is None


def test_kubric_views_and_factor(layouts, tmp_path):
    scene, _ = _ingest(layouts["kubric4d"], tmp_path, kubric=KubricConfig(eval_views=(0,), eval_time_step=1))
    assert set(scene.splits["val"].camera_ids) == {0}
    store = ArtifactStore(StoreSpec(root=tmp_path / "s2"))
    half = ingest_stage(describe_scene(layouts["kubric4d"]), IngestConfig(factor=2, require_depth=False), store)
    assert (half.splits["train"].width, half.splits["train"].height) == (32, 24)


def test_nsff_round_trip(layouts, tmp_path):
    scene, store = _ingest(layouts["nsff"], tmp_path)
    truth, train = layouts["truth"], scene.splits["train"]
    assert not scene.metric_scale and scene.world_up is None and train.depth_m is None
    np.testing.assert_allclose(store.get_array(train.cam_from_world), truth["cam_from_world"], atol=1e-9)
    K = store.get_array(train.intrinsics)
    np.testing.assert_allclose(K[:, 0, 0], truth["intrinsics"][:, 0, 0], rtol=1e-9)
    # LLFF has no principal point: the image centre, (W - 1) / 2 in pastel's pixels
    assert K[0, 0, 2] == (train.width - 1) / 2 and K[0, 1, 2] == (train.height - 1) / 2
    np.testing.assert_array_equal(store.get_array(train.dynamic_mask), truth["dynamic_mask"])


def test_video_and_image_folder_hold_the_frames(layouts, tiny_ingested, tmp_path):
    frames = {}
    for kind in ("video", "images"):
        scene, store = _ingest(layouts[kind], tmp_path / kind)
        train = scene.splits["train"]
        assert train.cam_from_world is None and train.intrinsics is None and not scene.metric_scale
        frames[kind] = store.get_array(train.rgb)
    np.testing.assert_array_equal(frames["video"], frames["images"])  # FFV1 is lossless
    assert frames["images"].shape == (12, 48, 64, 3)


def test_casual_frame_selection_resize_and_intrinsics(layouts, tmp_path):
    cfg = CasualConfig(frame_step=3, start_frame=1, max_frames=3, max_side_px=32, intrinsics=(80.0, 80.0, 31.5, 23.5))
    scene, store = _ingest(layouts["images"], tmp_path, casual=cfg)
    train = scene.splits["train"]
    assert train.item_ids == ("00001", "00004", "00007") and (train.width, train.height) == (32, 24)
    K = store.get_array(train.intrinsics)[0]
    np.testing.assert_allclose(K[[0, 1, 0, 1], [0, 1, 2, 2]], [40.0, 40.0, 15.5, 11.5])


def test_real_cockatoo_video(tmp_path):
    scene, store = _ingest(VIDEOS / "cockatoo.mp4", tmp_path, casual=CasualConfig(frame_step=20, max_side_px=320))
    train = scene.splits["train"]
    assert scene.source.name == "cockatoo" and scene.fps == pytest.approx(20.0)
    assert (train.width, train.height) == (320, 180) and train.num_frames == 14
    assert train.item_ids[:3] == ("00000", "00020", "00040")
    rgb = store.get_array(train.rgb)
    assert rgb.std() > 20  # real content, not a blank decode


def test_real_short_video_all_frames(tmp_path):
    scene, _ = _ingest(VIDEOS / "realshort.mp4", tmp_path)
    assert scene.splits["train"].num_frames == 36 and scene.fps == pytest.approx(30.0, abs=0.05)


# --- failure paths: a typed error naming the file and what was expected ----------------------------------


def _copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    return dst


def test_nsff_image_count_mismatch(layouts, tmp_path):
    root = _copy(layouts["nsff"], tmp_path)
    (root / "images" / "00011.png").unlink()
    with pytest.raises(SceneError, match="11 images but poses_bounds.npy has 12 poses"):
        _ingest(root, tmp_path)


def test_nsff_malformed_poses(layouts, tmp_path):
    root = _copy(layouts["nsff"], tmp_path)
    np.save(root / "poses_bounds.npy", np.zeros((12, 15)))
    with pytest.raises(SceneError, match=r"poses_bounds.npy: shape \(12, 15\) but expected \(N, 17\)"):
        _ingest(root, tmp_path)


def test_kubric_missing_input_view(layouts, tmp_path):
    root = _copy(layouts["kubric4d"], tmp_path)
    (root / "scn00007_p0_v4.json").unlink()
    with pytest.raises(SceneError, match="input view 4 has no metadata"):
        _ingest(root, tmp_path)


def test_kubric_truncated_camera_list(layouts, tmp_path):
    root = _copy(layouts["kubric4d"], tmp_path)
    path = root / "scn00007_p0_v4.json"
    meta = json.loads(path.read_text())
    meta["camera"]["positions"] = meta["camera"]["positions"][:-1]
    path.write_text(json.dumps(meta))
    with pytest.raises(SceneError, match="num_frames 12 but 12 quaternions and 11 positions") as info:
        _ingest(root, tmp_path)
    assert info.value.path == path


def test_video_that_does_not_decode(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(200))
    with pytest.raises(SceneError, match="broken.mp4: "):
        _ingest(bad, tmp_path)


def test_a_file_that_is_not_a_video(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    with pytest.raises(SceneError, match="a file scene must be a video"):
        describe_scene(path)


def test_one_frame_is_too_few(layouts, tmp_path):
    with pytest.raises(SceneError, match=r"1 image\(s\) selected; need at least 2"):
        _ingest(layouts["images"], tmp_path, casual=CasualConfig(start_frame=11))
