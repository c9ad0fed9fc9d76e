"""Rigid (SE(3)) and similarity (Sim(3)) transforms, rotations and quaternions.

Transforms are 4x4 homogeneous matrices named ``<to>_from_<from>``; a Sim(3)
is ``[[s R, t], [0, 1]]``. Quaternions are ``(w, x, y, z)``
(``conventions.QUATERNION_ORDER``). Every function accepts leading batch
dimensions and keeps the input dtype (use float64 for poses).
"""

import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.errors import ConventionError, ShapeError


def _check_last(x: Tensor, shape: tuple[int, ...], what: str) -> None:
    if tuple(x.shape[-len(shape):]) != shape:
        raise ShapeError(what, tuple(x.shape), "(..., " + ", ".join(map(str, shape)) + ")")


def make_transform(
    rotation: Float[Tensor, "*B 3 3"], translation: Float[Tensor, "*B 3"]
) -> Float[Tensor, "*B 4 4"]:
    """Assemble ``[[R, t], [0, 1]]`` (R may carry a scale for a Sim(3))."""
    _check_last(rotation, (3, 3), "rotation")
    _check_last(translation, (3,), "translation")
    batch = torch.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1])
    out = torch.zeros(*batch, 4, 4, dtype=rotation.dtype, device=rotation.device)
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def se3_inverse(b_from_a: Float[Tensor, "*B 4 4"]) -> Float[Tensor, "*B 4 4"]:
    """Exact inverse of a rigid transform: ``a_from_b = [[R^T, -R^T t], [0, 1]]``."""
    _check_last(b_from_a, (4, 4), "transform")
    rot_t = b_from_a[..., :3, :3].transpose(-1, -2)
    return make_transform(rot_t, -(rot_t @ b_from_a[..., :3, 3:4])[..., 0])


def sim3_inverse(b_from_a: Float[Tensor, "*B 4 4"]) -> Float[Tensor, "*B 4 4"]:
    """Inverse of ``[[s R, t], [0, 1]]``: ``[[R^T / s, -R^T t / s], [0, 1]]``."""
    _check_last(b_from_a, (4, 4), "transform")
    s_rot = b_from_a[..., :3, :3]
    scale = torch.linalg.det(s_rot).abs().pow(1.0 / 3.0)[..., None, None]
    inv_rot = s_rot.transpose(-1, -2) / scale**2
    return make_transform(inv_rot, -(inv_rot @ b_from_a[..., :3, 3:4])[..., 0])


def sim3_scale(b_from_a: Float[Tensor, "*B 4 4"]) -> Float[Tensor, "*B"]:
    """The scale ``s`` of ``[[s R, t], [0, 1]]``."""
    return torch.linalg.det(b_from_a[..., :3, :3]).abs().pow(1.0 / 3.0)


def transform_points(
    b_from_a: Float[Tensor, "*#B 4 4"], points_in_a: Float[Tensor, "*#B N 3"]
) -> Float[Tensor, "*B N 3"]:
    """Apply a rigid or similarity transform to points (no homogeneous divide)."""
    _check_last(points_in_a, (3,), "points")
    rot = b_from_a[..., None, :3, :3]  # [*B, 1, 3, 3]
    return (rot @ points_in_a[..., None])[..., 0] + b_from_a[..., None, :3, 3]


def retarget_cam_from_world(
    cam_from_world: Float[Tensor, "*B 4 4"], new_from_world: Float[Tensor, "4 4"]
) -> Float[Tensor, "*B 4 4"]:
    """Express rigid camera poses in a new world frame related by a Sim(3).

    The camera stays rigid: its centre maps through ``new_from_world`` and its
    orientation is rotated by the Sim(3)'s rotation.
    """
    scale = sim3_scale(new_from_world)
    rot_new_from_world = new_from_world[:3, :3] / scale
    world_from_cam = se3_inverse(cam_from_world)
    centre_in_new = transform_points(new_from_world, world_from_cam[..., None, :3, 3])[..., 0, :]
    rot_cam_from_new = cam_from_world[..., :3, :3] @ rot_new_from_world.transpose(-1, -2)
    return make_transform(rot_cam_from_new, -(rot_cam_from_new @ centre_in_new[..., None])[..., 0])


def check_rotation(rotation: Tensor, atol: float = 1e-5, what: str = "rotation") -> None:
    """Raise ``ConventionError`` unless ``R R^T = I`` and ``det R = +1``.

    Validates untrusted input, so it takes any tensor and raises
    ``ShapeError`` itself for a wrong shape."""
    _check_last(rotation, (3, 3), what)
    eye = torch.eye(3, dtype=rotation.dtype, device=rotation.device)
    ortho_err = (rotation @ rotation.transpose(-1, -2) - eye).abs().amax().item()
    det = torch.linalg.det(rotation)
    det_err = (det - 1.0).abs().amax().item() if det.numel() else 0.0
    if ortho_err > atol or det_err > atol:
        raise ConventionError(
            f"{what} is not a rotation: max |R R^T - I| = {ortho_err:.2e}, "
            f"max |det R - 1| = {det_err:.2e} (expected both <= {atol:.0e})"
        )


def quat_to_rotmat(quat_wxyz: Float[Tensor, "*B 4"], normalize: bool = True) -> Float[Tensor, "*B 3 3"]:
    """Rotation matrix of a quaternion ``(w, x, y, z)``.

    Raises ``ConventionError`` for a zero quaternion, or for a non-unit one
    when ``normalize`` is False.
    """
    _check_last(quat_wxyz, (4,), "quaternion")
    norm = quat_wxyz.norm(dim=-1, keepdim=True)
    if (norm == 0).any():
        raise ConventionError("zero quaternion has no rotation")
    if normalize:
        quat_wxyz = quat_wxyz / norm
    elif ((norm - 1.0).abs() > 1e-5).any():
        raise ConventionError(f"quaternion norm {norm.flatten().tolist()} but expected 1")
    w, x, y, z = quat_wxyz.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(*quat_wxyz.shape[:-1], 3, 3)


def rotmat_to_quat(rotation: Float[Tensor, "*B 3 3"]) -> Float[Tensor, "*B 4"]:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix.

    Uses the branch with the largest diagonal term (Shepperd's method), so it
    is accurate for all rotations including 180-degree ones.
    """
    _check_last(rotation, (3, 3), "rotation")
    m = rotation
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    # Four candidate (unnormalised) quaternions, each stable when its lead term is large.
    m01, m02, m10, m12, m20, m21 = m[..., 0, 1], m[..., 0, 2], m[..., 1, 0], m[..., 1, 2], m[..., 2, 0], m[..., 2, 1]
    cand = torch.stack(
        [
            torch.stack([1 + trace, m21 - m12, m02 - m20, m10 - m01], -1),
            torch.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            torch.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            torch.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )  # [*B, 4 candidates, 4]
    lead = torch.stack([trace, m00, m11, m22], -1).argmax(-1)  # [*B]
    quat = torch.take_along_dim(cand, lead[..., None, None].expand(*lead.shape, 1, 4), dim=-2)[..., 0, :]
    quat = quat / quat.norm(dim=-1, keepdim=True)
    return torch.where(quat[..., :1] < 0, -quat, quat)


def axis_angle_to_rotmat(axis_angle: Float[Tensor, "*B 3"]) -> Float[Tensor, "*B 3 3"]:
    """Rodrigues' formula: rotation by ``|v|`` radians about ``v / |v|``."""
    _check_last(axis_angle, (3,), "axis_angle")
    angle = axis_angle.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    # sin(x/2)/x is smooth at 0; use its Taylor expansion there.
    small = angle < 1e-8
    safe = torch.where(small, torch.ones_like(angle), angle)
    sinc_half = torch.where(small, 0.5 - angle**2 / 48.0, torch.sin(half) / safe)
    quat = torch.cat([torch.cos(half), axis_angle * sinc_half], dim=-1)
    return quat_to_rotmat(quat)


def look_at(
    eye_in_world: Float[Tensor, "*#B 3"],
    target_in_world: Float[Tensor, "*#B 3"],
    up_in_world: Float[Tensor, "*#B 3"],
) -> Float[Tensor, "*B 4 4"]:
    """``cam_from_world`` of an OpenCV camera at ``eye`` looking at ``target``.

    The camera's -y axis (image up) is as close to ``up`` as possible.

    Raises:
        ConventionError: if eye == target or the view direction is parallel to up.

    >>> T = look_at(torch.tensor([0., 0., -2.]), torch.zeros(3), torch.tensor([0., -1., 0.]))
    >>> torch.allclose(T[:3, :3], torch.eye(3))
    True
    """
    forward = target_in_world - eye_in_world
    fnorm = forward.norm(dim=-1, keepdim=True)
    if (fnorm < 1e-12).any():
        raise ConventionError("look_at: eye and target coincide")
    forward = forward / fnorm
    right = torch.linalg.cross(forward, up_in_world.expand_as(forward))
    rnorm = right.norm(dim=-1, keepdim=True)
    if (rnorm < 1e-9).any():
        raise ConventionError("look_at: view direction is parallel to the up vector")
    right = right / rnorm
    down = torch.linalg.cross(forward, right)
    rot_cam_from_world = torch.stack([right, down, forward], dim=-2)  # rows = camera axes
    trans = -(rot_cam_from_world @ eye_in_world[..., None])[..., 0]
    return make_transform(rot_cam_from_world, trans)


def camera_centers(cam_from_world: Float[Tensor, "*B 4 4"]) -> Float[Tensor, "*B 3"]:
    """Camera centres in world: ``-R^T t``."""
    rot = cam_from_world[..., :3, :3]
    return -(rot.transpose(-1, -2) @ cam_from_world[..., :3, 3:4])[..., 0]


def quat_slerp(
    q0: Float[Tensor, "*#B 4"], q1: Float[Tensor, "*#B 4"], t: Float[Tensor, "*#B"]
) -> Float[Tensor, "*B 4"]:
    """Spherical linear interpolation of unit quaternions along the shorter arc,
    elementwise over broadcast batch dimensions.

    ``t = 0`` gives ``q0``, ``t = 1`` gives ``q1`` (or ``-q1``, the same rotation).
    """
    q0 = q0 / q0.norm(dim=-1, keepdim=True)
    q1 = q1 / q1.norm(dim=-1, keepdim=True)
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)  # q and -q are the same rotation: take the short way
    dot = dot.abs().clamp(max=1.0)
    t = t[..., None]
    omega = torch.arccos(dot)
    sin_omega = torch.sin(omega)
    near = sin_omega < 1e-9  # (nearly) identical: linear interpolation is exact to rounding
    safe = torch.where(near, torch.ones_like(sin_omega), sin_omega)
    w0 = torch.where(near, 1 - t, torch.sin((1 - t) * omega) / safe)
    w1 = torch.where(near, t, torch.sin(t * omega) / safe)
    out = w0 * q0 + w1 * q1
    return out / out.norm(dim=-1, keepdim=True)


def interpolate_cam_from_world(
    cam_from_world_0: Float[Tensor, "*#B 4 4"], cam_from_world_1: Float[Tensor, "*#B 4 4"], t: Float[Tensor, "*#B"]
) -> Float[Tensor, "*B 4 4"]:
    """Poses between two cameras, elementwise: SLERP of the orientation, linear
    interpolation of the camera centre (not of ``t = -R C``, which would bend
    the path)."""
    q0, q1 = rotmat_to_quat(cam_from_world_0[..., :3, :3]), rotmat_to_quat(cam_from_world_1[..., :3, :3])
    rot = quat_to_rotmat(quat_slerp(q0, q1, t))
    c0, c1 = camera_centers(cam_from_world_0), camera_centers(cam_from_world_1)
    centres = (1 - t[..., None]) * c0 + t[..., None] * c1
    return make_transform(rot, -(rot @ centres[..., None])[..., 0])


def quat_multiply(a_wxyz: Float[Tensor, "*B 4"], b_wxyz: Float[Tensor, "*B 4"]) -> Float[Tensor, "*B 4"]:
    """Hamilton product ``a b`` (rotate by b, then by a), quaternions ``(w, x, y, z)``."""
    aw, ax, ay, az = a_wxyz.unbind(-1)
    bw, bx, by, bz = b_wxyz.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def rot6d_to_rotmat(rot6d: Float[Tensor, "*B 6"]) -> Float[Tensor, "*B 3 3"]:
    """The continuous 6D rotation representation (Zhou et al. 2019): Gram-Schmidt on two rows.

    Rows as in PyTorch3D's ``rotation_6d_to_matrix``; ``rotmat_to_rot6d`` is its inverse.
    """
    _check_last(rot6d, (6,), "rot6d")
    b1 = torch.nn.functional.normalize(rot6d[..., :3], dim=-1)
    a2 = rot6d[..., 3:]
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    return torch.stack([b1, b2, torch.cross(b1, b2, dim=-1)], dim=-2)


def rotmat_to_rot6d(rotation: Float[Tensor, "*B 3 3"]) -> Float[Tensor, "*B 6"]:
    _check_last(rotation, (3, 3), "rotation")
    return rotation[..., :2, :].reshape(*rotation.shape[:-2], 6)
