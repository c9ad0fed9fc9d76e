"""End-to-end generation of the tiny preset: the layout, its JSON files,
determinism per seed and the all-or-nothing write."""

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio.images import read_png
from pastel_core.synth import SynthConfig, SynthPreset, generate_scene, presets
from tests.synth.scene_files import load_json, split_names

TINY = presets[SynthPreset.TINY]


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_presets_sizes():
    tiny, demo, bench = (presets[p] for p in SynthPreset)
    assert tiny.width_px <= 64 and tiny.height_px <= 48 and tiny.num_train_frames <= 12
    assert (demo.width_px, demo.height_px, demo.num_train_frames) == (160, 120, 48)
    assert (bench.width_px, bench.height_px, bench.num_train_frames) == (360, 480, 200)
    for cfg in presets.values():
        assert cfg.width_px % 2 == 0 and cfg.height_px % 2 == 0
        assert 0.9 <= cfg.focal_over_width <= 1.0


def test_config_is_frozen_and_strict():
    with pytest.raises(ValidationError):
        TINY.width_px = 32
    with pytest.raises(ValidationError):
        SynthConfig(**{**TINY.model_dump(), "width_px": 63})  # odd size
    with pytest.raises(ValidationError):
        SynthConfig(**TINY.model_dump(), colour="red")  # unknown field
    assert all(f.description for f in SynthConfig.model_fields.values())


def test_layout_files_exist_with_shapes(synth_tiny):
    root = synth_tiny
    width, height = TINY.width_px, TINY.height_px
    train, val, beyond = (split_names(root, s) for s in ("train", "val", "beyond"))
    assert len(train) == TINY.num_train_frames
    assert len(val) == 2 * len(range(0, TINY.num_train_frames, TINY.val_time_stride))
    assert len(beyond) == TINY.num_beyond_cameras * TINY.num_beyond_times
    for item in train + val + beyond:
        assert layout.camera_path(root, item).is_file()
        for factor in (1, 2):
            rgb = read_png(layout.rgb_path(root, factor, item))
            assert rgb.shape == (height // factor, width // factor, 4) and rgb.dtype == np.uint8
            assert (rgb[..., 3] == 255).all()
            mask = read_png(layout.dynamic_mask_path(root, factor, item))
            assert mask.shape == (height // factor, width // factor) and mask.dtype == np.uint8
            assert set(np.unique(mask)) <= {0, 255}
    for item in train:
        for factor in (1, 2):
            depth = np.load(layout.depth_path(root, factor, item))
            assert depth.shape == (height // factor, width // factor, 1) and depth.dtype == np.float32
        assert (np.load(layout.depth_path(root, 1, item)) > 0).all()  # the room is closed
    for split, items in (("val", val), ("beyond", beyond)):
        for item in items:
            assert not layout.depth_path(root, 1, item).exists()  # DyCheck: train only
            for path in (
                layout.covisible_path(root, 2, split, item),
                layout.unseen_path(root, 2, split, item),
            ):
                mask = read_png(path)
                assert mask.shape == (height // 2, width // 2) and set(np.unique(mask)) <= {0, 255}
    # Nothing else besides the documented files (and no staging leftovers beside the scene).
    expected = 7 * len(train) + 7 * (len(val) + len(beyond)) + 3 + 5
    assert len(list(p for p in root.rglob("*") if p.is_file())) == expected
    assert [p.name for p in root.parent.iterdir()] == [root.name]


def test_json_files(synth_tiny):
    root = synth_tiny
    splits = {s: load_json(layout.split_path(root, s)) for s in ("train", "val", "beyond")}
    assert set(splits["train"]["camera_ids"]) == {0}
    assert set(splits["val"]["camera_ids"]) == {1, 2}
    assert min(splits["beyond"]["camera_ids"]) >= 3
    for split in splits.values():
        assert split["frame_names"] == [
            layout.item_id(c, t) for c, t in zip(split["camera_ids"], split["time_ids"], strict=True)
        ]
    dataset = load_json(layout.dataset_json_path(root))
    train, val, beyond = (splits[s]["frame_names"] for s in ("train", "val", "beyond"))
    assert dataset["ids"] == train + val and dataset["count"] == len(train) + len(val)
    assert dataset["num_exemplars"] == len(train)
    assert (dataset["train_ids"], dataset["val_ids"], dataset["beyond_ids"]) == (train, val, beyond)
    metadata = load_json(layout.metadata_json_path(root))
    assert set(metadata) == set(train + val + beyond)
    for split in splits.values():
        for name, cam, t in zip(split["frame_names"], split["camera_ids"], split["time_ids"], strict=True):
            assert metadata[name] == {"warp_id": t, "appearance_id": t, "camera_id": cam}

    scene = load_json(layout.scene_json_path(root))
    synth = load_json(layout.synth_json_path(root))
    assert scene["center"] == pytest.approx(synth["lookat_m"])
    assert scene["scale"] == pytest.approx(1.0 / (0.5 * max(TINY.room_size_m)))
    assert scene["scale"] != 1.0 and np.linalg.norm(scene["center"]) > 0
    depths = np.stack([np.load(layout.depth_path(root, 1, n)) for n in train])
    assert scene["near"] == pytest.approx(0.9 * depths.min() * scene["scale"], rel=1e-5)
    assert scene["far"] == pytest.approx(1.1 * depths.max() * scene["scale"], rel=1e-5)

    extra = load_json(layout.extra_json_path(root))
    assert extra["factor"] == 2 and extra["fps"] == 30.0 and extra["up"] == [0.0, 1.0, 0.0]
    assert extra["lookat"] == pytest.approx([0.0, 0.0, 0.0])
    room = np.array(TINY.room_size_m)
    bbox = np.array(extra["bbox"])  # normalised
    assert (bbox[1] - bbox[0]) == pytest.approx(room * scene["scale"])

    assert synth["preset"] == "tiny" and synth["seed"] == 0 and synth["config"] == TINY.model_dump(mode="json")
    moving = [o for o in synth["objects"] if o["moving"]]
    static = [o for o in synth["objects"] if not o["moving"] and o["kind"] != "room"]
    assert TINY.min_moving_objects <= len(moving) <= TINY.max_moving_objects
    assert len(static) >= 3
    assert len({o["material"] for o in synth["objects"] if o["kind"] == "room"}) == 6
    text = layout.dataset_json_path(root).read_text()
    assert text == json.dumps(dataset, indent=2, sort_keys=True) + "\n"


def test_same_seed_is_byte_identical(synth_tiny, synth_tiny_again):
    a, b = _files(synth_tiny), _files(synth_tiny_again)
    assert a.keys() == b.keys()
    differing = [name for name in a if a[name] != b[name]]
    assert differing == []


def test_other_seed_differs(synth_tiny, synth_tiny_seed1):
    a, b = _files(synth_tiny), _files(synth_tiny_seed1)
    rgb = [n for n in a if n.startswith("rgb/1x/")]
    assert all(a[n] != b[n] for n in rgb)
    assert a["camera/0_00003.json"] != b["camera/0_00003.json"]  # camera jitter and arc
    objects_a = json.loads(a["pastel_synth.json"])["objects"]
    objects_b = json.loads(b["pastel_synth.json"])["objects"]
    assert objects_a != objects_b  # placement, sizes, materials


def test_refuses_non_empty_out_dir(tmp_path):
    out = tmp_path / "scene"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not an empty folder"):
        generate_scene(out, "tiny", seed=0)
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_crash_leaves_nothing(tmp_path, monkeypatch):
    import pastel_core.synth.generate as gen

    def boom(*args, **kwargs):
        raise RuntimeError("injected failure after the training frames")

    monkeypatch.setattr(gen, "_render_eval", boom)
    small = SynthConfig(**{**TINY.model_dump(), "num_train_frames": 3})
    with pytest.raises(RuntimeError, match="injected"):
        generate_scene(tmp_path / "scene", "tiny", seed=0, config=small)
    assert list(tmp_path.iterdir()) == []  # neither the scene nor its staging folder


def test_empty_out_dir_is_accepted_and_summary(tmp_path):
    out = tmp_path / "scene"
    out.mkdir()
    small = SynthConfig(**{**TINY.model_dump(), "num_train_frames": 4, "num_beyond_cameras": 1})
    summary = generate_scene(out, SynthPreset.TINY, seed=3, config=small)
    assert summary.out_dir == out and summary.preset is SynthPreset.TINY and summary.seed == 3
    assert (summary.num_train, summary.num_val, summary.num_beyond) == (4, 4, 2)
    assert (summary.width_px, summary.height_px) == (TINY.width_px, TINY.height_px)
    assert summary.seconds > 0
    assert len(split_names(out, "train")) == 4
