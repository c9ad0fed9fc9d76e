"""Small panorama inputs with known geometry: a few frames on an arc looking at one point."""

import math

import torch

from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at
from pastel_core.panorama.build import PanoramaInputs

F64 = torch.float64
UP = torch.tensor([0.0, 1.0, 0.0], dtype=F64)


def panorama_inputs(num_frames=5, h=12, w=16, seed=0, world_up=UP) -> PanoramaInputs:
    gen = torch.Generator().manual_seed(seed)
    eyes = torch.stack([torch.tensor([math.cos(a) * 3, 1.5, math.sin(a) * 3], dtype=F64)
                        for a in torch.linspace(-0.4, 0.4, num_frames).tolist()])
    cams = look_at(eyes, torch.tensor([0.0, 1.0, 0.0], dtype=F64).expand(num_frames, 3), UP.expand(num_frames, 3))
    K = intrinsics_matrix(14.0, 14.0, (w - 1) / 2, (h - 1) / 2).expand(num_frames, 3, 3).contiguous()
    depth = (torch.rand(num_frames, h, w, generator=gen, dtype=F64) * 3 + 1.0).float()
    depth[0, 0, :3] = 0.0  # a few invalid pixels
    rgb = torch.randint(0, 256, (num_frames, h, w, 3), generator=gen, dtype=torch.uint8)
    return PanoramaInputs(depth.numpy(), rgb.numpy(), cams, K, world_up)
