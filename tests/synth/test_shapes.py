"""Analytic intersections, pinned to hand-computed values."""

import math

import torch

from pastel_core.geometry.se3 import axis_angle_to_rotmat, make_transform, se3_inverse
from pastel_core.synth.shapes import (
    ShapeKind,
    intersect_boxes,
    intersect_room,
    intersect_spheres,
    normals_in_object,
    room_face,
)

ORIGIN = torch.zeros(3)


def test_sphere_front_hit_and_miss():
    dirs = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    t = intersect_spheres(ORIGIN, dirs, torch.tensor([[0.0, 0.0, 5.0]]), torch.tensor([1.0]))
    assert t.shape == (1, 4)
    assert t[0, 0].item() == 4.0 and t[0, 1].item() == 2.0  # t scales with 1 / |d|
    assert math.isinf(t[0, 2].item()) and math.isinf(t[0, 3].item())  # misses and behind


def test_rotated_box():
    # A unit cube at z = 3 turned 45 degrees about y: its front edge is at 3 - sqrt(0.5).
    rot = axis_angle_to_rotmat(torch.tensor([0.0, math.pi / 4, 0.0]))
    world_from_box = make_transform(rot, torch.tensor([0.0, 0.0, 3.0]))
    box_from_world = se3_inverse(world_from_box)[None]
    dirs = torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    t = intersect_boxes(ORIGIN, dirs, box_from_world, torch.full((1, 3), 0.5))
    assert abs(t[0, 0].item() - (3.0 - math.sqrt(0.5))) < 1e-6
    assert math.isinf(t[0, 1].item()) and math.isinf(t[0, 2].item())


def test_room_exit_and_faces():
    low, high = torch.tensor([-4.0, 0.0, -4.0]), torch.tensor([4.0, 3.0, 4.0])
    origin = torch.tensor([1.0, 1.5, 0.0])
    dirs = torch.tensor([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.5, 0.0], [-1.0, 0.0, 1.0]])
    t = intersect_room(origin, dirs, low, high)
    assert t.tolist() == [3.0, 1.5, 3.0, 4.0]
    hits = origin + t[:, None] * dirs
    centre, half = torch.tensor([0.0, 1.5, 0.0]), torch.tensor([4.0, 1.5, 4.0])
    faces = room_face(hits - centre, half)
    assert faces.tolist() == [1, 2, 3, 5]  # +x wall, floor, ceiling, +z wall (x = -3 < 4)


def test_normals():
    points = torch.tensor([[0.5, 0.1, -0.2], [0.0, -1.5, 0.3], [0.0, 0.0, 2.0]])
    kinds = torch.tensor([ShapeKind.BOX, ShapeKind.ROOM, ShapeKind.SPHERE])
    half = torch.tensor([[0.5, 0.5, 0.5], [4.0, 1.5, 4.0], [2.0, 2.0, 2.0]])
    normals = normals_in_object(points, kinds, half)
    assert normals.tolist() == [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ]  # room: inward (floor up)
