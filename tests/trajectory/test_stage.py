"""The panorama and trajectory stages end to end on the ``tiny`` synthetic
scene (a panning video): the Omega_R reading keeps every M_t hull narrower
than half the panorama, and the horizontal searches of Eq. 6 pick the two
ends of the pan."""

import pytest
import torch

from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.geometry.se3 import camera_centers
from pastel_core.panorama.stage import PanoramaConfig, load_hulls, panorama_stage
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.synth.generate import generate_scene
from pastel_core.trajectory.config import TrajectoryConfig
from pastel_core.trajectory.stage import trajectory_stage


def test_stages_on_a_panning_video(tiny_scene, tmp_path):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    scene = ingest_stage(describe_scene(tiny_scene), IngestConfig(), store)
    panorama = panorama_stage(scene, PanoramaConfig(width_px=512, height_px=512), store)
    num_frames = scene.splits["train"].num_frames
    assert panorama.stats.frames_spanning_half_width == 0
    traj = trajectory_stage(scene, panorama, TrajectoryConfig(), store)
    starts = [t.start_frame for t in traj.trajectories]
    directions = [t.direction_uv for t in traj.trajectories]
    left = min(range(len(directions)), key=lambda i: abs(directions[i][0] + 1) + abs(directions[i][1]))  # m = M/2
    right = len(directions) - 1  # m = M: d = (1, 0)
    assert {starts[left], starts[right]} == {0, num_frames - 1}
    centre = torch.tensor(traj.centre_in_world, dtype=torch.float64)
    for record in traj.trajectories:
        last = torch.from_numpy(store.get_array(record.cam_from_world))[-1]
        to_centre = centre - camera_centers(last)
        assert float(last[2, :3] @ to_centre / to_centre.norm()) > 1 - 1e-9  # looks at P^c
    for report in (traj.coverage, *traj.baseline_coverage.values()):
        assert 0 < report.new_fraction <= 1 - report.observed_fraction + 1e-9
    assert set(traj.figures) == {"panorama", "coverage", "top_view"}


@pytest.fixture(scope="module")
def room_scene(tmp_path_factory):
    """Tiny room, seed 4: the spherical centre lands less than R in front of the back wall in every frame."""
    root = tmp_path_factory.mktemp("room") / "room-seed4"
    generate_scene(root, "tiny", 4, shape="room")
    return root


def test_a_room_whose_back_wall_lies_within_r_still_gets_its_trajectories(room_scene, tmp_path):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    scene = ingest_stage(describe_scene(room_scene), IngestConfig(splits=("train",)), store)
    panorama = panorama_stage(scene, PanoramaConfig(width_px=512, height_px=512), store)
    assert panorama.omega_relaxed.startswith("0 of 12 frames")
    assert panorama.omega_radius_m is None or panorama.omega_radius_m < panorama.search_radius_m
    traj = trajectory_stage(scene, panorama, TrajectoryConfig(compare_baselines=False), store)
    assert len(traj.trajectories) == 8
    hulls = load_hulls(panorama, store)
    assert sum(len(h) > 0 for h in hulls) == panorama.omega_frames >= 1
    assert all(len(hulls[t.start_frame]) > 0 for t in traj.trajectories)
