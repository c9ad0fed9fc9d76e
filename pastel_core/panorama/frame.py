"""The panorama frame: origin at the spherical centre P^c, +z along the world
up, +x along the horizontal part of the cameras' mean viewing direction, so
that what the video looks at sits at the panorama's centre column (u = W / 2)
and the trajectory search's ``(u - W/2, v - H/2)`` is measured from it."""

import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.errors import ConventionError
from pastel_core.geometry.se3 import make_transform


def estimate_world_up(cam_from_world: Float[Tensor, "T 4 4"]) -> Float[Tensor, "3"]:
    """World up from cameras held without roll, used when the dataset gives no up.

    Their x axes are then horizontal, so up is the direction most orthogonal
    to all of them (the least eigenvector of ``sum x x^T``), signed like the
    mean image-up axis (-y, OpenCV). When the x axes do not span a plane (all
    cameras face one way), the mean image-up axis made orthogonal to them is
    used instead.
    """
    x_axes = cam_from_world[:, 0, :3]
    mean_up = -cam_from_world[:, 1, :3].mean(0)
    if mean_up.norm() < 1e-6:
        raise ConventionError("cannot estimate world up: the cameras' up axes cancel out")
    evals, evecs = torch.linalg.eigh(x_axes.T @ x_axes)
    if evals[1] > 1e-3 * evals[2]:  # x axes span a plane: its normal is up
        up = evecs[:, 0]
    else:
        x_mean = evecs[:, 2]
        up = mean_up - (mean_up @ x_mean) * x_mean
    up = up if float(up @ mean_up) >= 0 else -up
    return up / up.norm()


def mean_viewing_direction(cam_from_world: Float[Tensor, "T 4 4"]) -> Float[Tensor, "3"]:
    """Mean optical axis (+z of each camera) in world coordinates."""
    forward = cam_from_world[:, 2, :3].mean(0)
    return forward / forward.norm().clamp_min(1e-12)


def pano_from_world(
    centre_in_world: Float[Tensor, "3"], world_up: Float[Tensor, "3"], forward_in_world: Float[Tensor, "3"]
) -> Float[Tensor, "4 4"]:
    """Rigid ``pano_from_world``: z = up, x = forward made horizontal, y = z x x.

    Raises:
        ConventionError: if the viewing direction is (nearly) vertical.
    """
    z_axis = world_up / world_up.norm()
    x_axis = forward_in_world - (forward_in_world @ z_axis) * z_axis
    if x_axis.norm() < 1e-3:
        raise ConventionError("the cameras look straight up or down: no horizontal reference for theta = 0")
    x_axis = x_axis / x_axis.norm()
    y_axis = torch.linalg.cross(z_axis, x_axis)
    rot = torch.stack([x_axis, y_axis, z_axis])  # rows: panorama axes in world
    return make_transform(rot, -(rot @ centre_in_world))
