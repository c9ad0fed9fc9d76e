"""Point clouds as binary PLY through Open3D (imported lazily: it is slow to
import and needs Debian's libusb-1.0-0)."""

from pathlib import Path

import numpy as np

from pastel_core.errors import ArtifactError, ShapeError


def write_ply(path: Path, points: np.ndarray, colors: np.ndarray | None = None) -> None:
    """Write ``points`` float ``[N, 3]`` (and ``colors`` float ``[N, 3]`` in [0, 1])
    as a binary PLY; Open3D quantises colours to uint8. Not atomic by itself:
    the store writes to a temporary path."""
    import open3d as o3d

    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ShapeError("points", points.shape, "(N, 3)")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if colors is not None:
        colors = np.asarray(colors, dtype=np.float64)
        if colors.shape != points.shape:
            raise ShapeError("colors", colors.shape, f"{points.shape}")
        cloud.colors = o3d.utility.Vector3dVector(colors)
    if not o3d.io.write_point_cloud(str(path), cloud, write_ascii=False):
        raise ArtifactError(path, "Open3D could not write the PLY file")


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """``(points [N, 3] float64, colors [N, 3] float64 or None)`` of a PLY file."""
    import open3d as o3d

    path = Path(path)
    if not path.is_file():
        raise ArtifactError(path, "PLY file is missing")
    cloud = o3d.io.read_point_cloud(str(path), format="ply")
    points = np.asarray(cloud.points)
    if points.size == 0 and path.stat().st_size > 0 and b"element vertex 0" not in path.read_bytes()[:512]:
        raise ArtifactError(path, "not a readable PLY point cloud")
    colors = np.asarray(cloud.colors) if cloud.has_colors() else None
    return points, colors
