"""The merged static cloud as a store artifact: built once by the expand
stage, read back exactly (float32 positions, uint8 colours, float32 spacing)
by the fit stage."""

import numpy as np
import torch

from pastel_core.artifacts.expand import StaticCloudArtifact
from pastel_core.artifacts.models import MediaType
from pastel_core.errors import ArtifactError
from pastel_core.expand.points import StaticCloudStats
from pastel_core.expand.warp import SplatPoints
from pastel_core.fileio.ply import write_ply
from pastel_core.fileio.store import ArtifactStore


def publish_static_cloud(cloud: SplatPoints, stats: StaticCloudStats, store: ArtifactStore) -> StaticCloudArtifact:
    xyz, rgb = cloud.points_in_world.numpy(), cloud.rgb.numpy()
    return StaticCloudArtifact(
        points=store.put_array(xyz, "merged static cloud positions float32 [N, 3], world metres"),
        rgb=store.put_array(rgb, "merged static cloud colours uint8 [N, 3]"),
        spacing_m=store.put_array(cloud.spacing_m.numpy(), "merged static cloud spacing float32 [N], metres"),
        ply=store.put_file(MediaType.PLY, lambda p: write_ply(p, xyz.astype(np.float64), rgb.astype(np.float64) / 255),
                           "merged static cloud, world metres"),
        num_points=len(xyz), voxel_size_m=stats.voxel_size_m)


def load_static_cloud(cloud: StaticCloudArtifact, store: ArtifactStore) -> SplatPoints:
    xyz, rgb, spacing = (store.get_array(ref) for ref in (cloud.points, cloud.rgb, cloud.spacing_m))
    if xyz.shape != (cloud.num_points, 3) or rgb.shape != (cloud.num_points, 3) or spacing.shape != (cloud.num_points,):
        raise ArtifactError(store.path_of(cloud.points), f"static cloud arrays {xyz.shape}, {rgb.shape}, "
                            f"{spacing.shape} disagree with its {cloud.num_points} points")
    return SplatPoints(torch.from_numpy(np.array(xyz, np.float32)), torch.from_numpy(np.array(rgb, np.uint8)),
                       torch.from_numpy(np.array(spacing, np.float32)))
