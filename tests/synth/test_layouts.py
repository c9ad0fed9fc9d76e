"""The scene shapes: each one's defining geometry, over many seeds (drawn, not rendered)."""

import math

import numpy as np
import pytest
import torch

from pastel_core.geometry.se3 import camera_centers
from pastel_core.synth.config import SceneShape, SynthPreset, presets
from pastel_core.synth.generate import _draw
from pastel_core.synth.layouts import shaped_config

SEEDS = range(12)


def _draw_shape(shape: SceneShape, seed: int, preset=SynthPreset.DEMO):
    return _draw(shaped_config(presets[preset], shape), seed)


def _mean_forward_xz(rig) -> np.ndarray:
    forward = rig.train_cam_from_world[:, 2, :3].mean(0).numpy()[[0, 2]]
    return forward / np.linalg.norm(forward)


def _back_wall(scene, rig) -> tuple[np.ndarray, float]:
    """The wall the cameras face: its inward normal (xz) and its distance from the look-at point."""
    forward = _mean_forward_xz(rig)
    axis = int(np.argmax(np.abs(forward)))
    sign = np.sign(forward[axis])
    half = np.array(scene.room_half_extent_m)[[0, 2]]
    lookat = np.array(scene.lookat_m)[[0, 2]]
    normal = np.zeros(2)
    normal[axis] = -sign
    return normal, float(half[axis] - sign * lookat[axis])


def test_arc_is_the_preset_itself():
    for preset in SynthPreset:
        assert shaped_config(presets[preset], "arc") == presets[preset]


@pytest.mark.parametrize("seed", SEEDS)
def test_room_faces_a_back_wall_close_behind_the_lookat(seed):
    scene, rig = _draw_shape(SceneShape.ROOM, seed)
    normal, behind = _back_wall(scene, rig)
    assert 0.8 - 1e-9 <= behind <= 1.1 + 1e-9
    assert float(-_mean_forward_xz(rig) @ normal) > math.cos(math.radians(25))  # facing the wall
    centres = camera_centers(rig.train_cam_from_world).numpy()[:, [0, 2]]
    lookat = np.array(scene.lookat_m)[[0, 2]]
    to_wall = behind + (centres - lookat) @ normal  # cameras' distance from the back wall
    assert (to_wall > 2.9).all() and (to_wall < 3.8).all()
    assert 10 - 1e-6 <= rig.arc_deg <= 20 + 1e-6


@pytest.mark.parametrize("seed", SEEDS)
def test_tabletop_objects_stand_on_a_table_against_the_wall(seed):
    scene, rig = _draw_shape(SceneShape.TABLETOP, seed)
    table, *on_top = [o for o in scene.objects if not o.moving]
    moving = [o for o in scene.objects if o.moving]
    pose = np.array(table.static_world_from_object)
    half = np.array(table.half_extent_m)
    top = 2 * half[1]
    assert pose[1, 3] == pytest.approx(half[1])  # on the floor
    normal, _ = _back_wall(scene, rig)
    axis = int(np.argmax(np.abs(normal)))
    room_half = np.array(scene.room_half_extent_m)[[0, 2]][axis]
    back_face = pose[[0, 2][axis], 3] + normal[axis] * -half[[0, 2][axis]]
    assert abs(abs(back_face) - room_half) < 0.02  # touching the wall
    assert on_top and len(moving) == 1
    for obj in on_top:
        centre = np.array(obj.static_world_from_object)[:3, 3]
        assert centre[1] - obj.half_extent_m[1] == pytest.approx(top)  # resting on the top
        assert (np.abs(centre[[0, 2]] - pose[[0, 2], 3]) <= half[[0, 2]]).all()  # within its edges
    path = moving[0].motion.world_from_object(torch.linspace(0, 1, 65, dtype=torch.float64))[:, :3, 3].numpy()
    assert path[:, 1].min() - moving[0].bound_radius_m >= top + 0.05 - 1e-9  # hovers over the table


@pytest.mark.parametrize("seed", SEEDS)
def test_orbit_sweeps_a_long_arc_close_to_the_objects(seed):
    scene, rig = _draw_shape(SceneShape.ORBIT, seed)
    assert 120 - 1e-6 <= rig.arc_deg <= 160 + 1e-6
    assert 1.8 <= rig.radius_m <= 2.3


@pytest.mark.parametrize("shape", list(SceneShape))
def test_every_shape_fits_every_preset(shape):
    for preset in SynthPreset:
        for seed in range(3):
            scene, rig = _draw_shape(shape, seed, preset)
            assert len(scene.objects) >= 4


def test_a_shape_whose_cameras_leave_the_room_is_refused():
    cfg = shaped_config(presets[SynthPreset.TINY], "room").model_copy(update={"camera_radius_m": (6.0, 6.0)})
    with pytest.raises(RuntimeError, match="outside the room"):
        _draw(cfg, 0)
