"""Gaussians as the standard 3D Gaussian Splatting PLY (the layout of Inria's
``save_ply`` that common splat viewers open): binary little-endian float32
vertices with ``x y z nx ny nz f_dc_0..2 opacity scale_0..2 rot_0..3``.
Stored before activation, as 3DGS does: opacity as a logit, scales as logs,
the quaternion (w, x, y, z), colour as the degree-0 SH coefficient
``(rgb - 0.5) / C0``. Written with numpy (a header and one structured array;
Open3D's legacy point cloud cannot write custom properties)."""

from pathlib import Path

import numpy as np

from pastel_core.errors import ArtifactError

SH_C0 = 0.28209479177387814
PROPERTIES = ("x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1",
              "scale_2", "rot_0", "rot_1", "rot_2", "rot_3")


def write_splat_ply(path: Path, means: np.ndarray, quats_wxyz: np.ndarray, log_scales: np.ndarray,
                    opacity_logits: np.ndarray, rgb: np.ndarray) -> None:
    n = len(means)
    columns = [means, np.zeros((n, 3)), (np.asarray(rgb) - 0.5) / SH_C0, np.asarray(opacity_logits).reshape(n, 1),
               log_scales, quats_wxyz / np.linalg.norm(quats_wxyz, axis=1, keepdims=True)]
    data = np.concatenate([np.asarray(c, np.float64).reshape(n, -1) for c in columns], 1).astype("<f4")
    header = "ply\nformat binary_little_endian 1.0\nelement vertex {}\n{}end_header\n".format(
        n, "".join(f"property float {p}\n" for p in PROPERTIES))
    with open(path, "wb") as handle:
        handle.write(header.encode("ascii"))
        handle.write(np.ascontiguousarray(data).tobytes())


def read_splat_ply(path: Path) -> dict[str, np.ndarray]:
    """The properties of a PLY written by ``write_splat_ply`` (float32 columns by name)."""
    raw = Path(path).read_bytes()
    end = raw.find(b"end_header\n")
    if not raw.startswith(b"ply\n") or end < 0:
        raise ArtifactError(path, "not a PLY file")
    lines = raw[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise ArtifactError(path, "expected a binary little-endian PLY")
    count = int(next(line.split()[2] for line in lines if line.startswith("element vertex")))
    names = [line.split()[2] for line in lines if line.startswith("property float")]
    body = raw[end + len(b"end_header\n"):]
    if len(body) != count * len(names) * 4:
        raise ArtifactError(path, f"{len(body)} bytes of vertex data but {count} vertices of {len(names)} floats")
    data = np.frombuffer(body, "<f4").reshape(count, len(names))
    return {name: data[:, i] for i, name in enumerate(names)}
