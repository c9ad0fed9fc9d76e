"""The panorama and trajectory task bodies on the tiny scene, without a server."""

import pytest

from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.panorama.stage import PanoramaConfig
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig
from pastel_core.trajectory.config import TrajectoryConfig, TrajectoryMethod
from tasks.ingest import ingest
from tasks.panorama import panorama
from tasks.trajectory import trajectory


@pytest.fixture(scope="module")
def stages(tiny_scene, tmp_path_factory):
    store = StoreSpec(root=tmp_path_factory.mktemp("store"))
    scene = ingest.fn(describe_scene(tiny_scene), IngestConfig(), store)
    pano = panorama.fn(scene, PanoramaConfig(width_px=512, height_px=512), store)
    return store, scene, pano


def test_panorama_manifest(stages):
    store, scene, pano = stages
    s = ArtifactStore(store)
    assert all(s.is_intact(r) for r in pano.refs())
    assert s.get_array(pano.frame_count).shape == (512, 512)
    offsets = s.get_array(pano.hull_offsets)
    assert len(offsets) == scene.stats.num_train + 1 and offsets[-1] == s.get_array(pano.hull_uv).shape[0]
    assert pano.stats.num_points == int((s.get_array(scene.splits["train"].depth_m) > 0).sum())
    assert 0 < pano.search_radius_m < pano.median_distance_m  # tan(60 / 2) < 1


@pytest.mark.parametrize("method", list(TrajectoryMethod))
def test_trajectory_manifest_for_every_method(stages, method):
    store, scene, pano = stages
    cfg = TrajectoryConfig(method=method, num_steps=9, num_random=10, compare_baselines=False)
    plan = trajectory.fn(scene, pano, cfg, store)
    s = ArtifactStore(store)
    assert plan.method == method.value and len(plan.trajectories) == 8
    assert all(s.is_intact(r) for r in plan.refs())
    assert set(plan.figures) == {"panorama", "coverage", "top_view"}
    for record in plan.trajectories:
        assert s.get_array(record.cam_from_world).shape == (9, 4, 4)
        assert len(record.source_frames) == 9
        assert (record.start_frame is None) == (method is TrajectoryMethod.LINEAR)
    assert 0 <= plan.coverage.new_fraction <= 1 and plan.baseline_coverage == {}


def test_baselines_are_compared_by_default(stages):
    store, scene, pano = stages
    plan = trajectory.fn(scene, pano, TrajectoryConfig(num_steps=9, num_random=10), store)
    assert set(plan.baseline_coverage) == {"linear", "cartesian-topk"}


def test_config_needs_enough_random_candidates():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="num_random"):
        TrajectoryConfig(num_random=4)

