"""The panorama as the 4D scene's environment: what a pixel shows where no
Gaussian covers it.

Views far outside the input (the synthetic ``beyond`` cameras) see regions
that no Gaussian reaches, and a constant background renders them black (on
the demo scene about 40% of the beyond-view pixels). The panorama stage
already holds a colour for every direction around the spherical centre P^c
that some frame observed; its holes are filled by OpenCV's Telea inpainting
on a reduced copy, and a pixel's ray is intersected with the sphere of the
median scene distance around P^c (the far root: cameras are inside it), whose
direction picks the panorama pixel (nearest). The render composites
``rgb + (1 - alpha) background``; training keeps the black background, so
the Gaussians are fitted exactly as before.
"""

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from torch import Tensor

from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.fileio.images import read_png
from pastel_core.fileio.store import ArtifactStore
from pastel_core.geometry.equirect import angles_from_points, pixel_index, uv_from_angles


@dataclass(frozen=True)
class PanoramaBackground:
    rgb: Tensor  # [h, w, 3] float in [0, 1], holes inpainted
    pano_from_world: Tensor  # [4, 4]
    radius_m: float

    @staticmethod
    def from_panorama(panorama: PanoramaArtifact, store: ArtifactStore, width: int = 512) -> "PanoramaBackground":
        rgb = read_png(store.verify(panorama.rgb))
        observed = (store.get_array(panorama.frame_count) > 0).astype(np.float32)
        size = (width, width // 2)
        # Mask-aware reduction: the mean colour of the observed fine pixels of each coarse one.
        weight = cv2.resize(observed, size, interpolation=cv2.INTER_AREA)
        colour = cv2.resize(rgb.astype(np.float32) * observed[..., None], size, interpolation=cv2.INTER_AREA)
        small = np.where(weight[..., None] > 0, colour / np.maximum(weight[..., None], 1e-6), 0).astype(np.uint8)
        holes = (weight == 0).astype(np.uint8)
        filled = cv2.inpaint(small, holes, 5, cv2.INPAINT_TELEA) if holes.any() else small
        return PanoramaBackground.from_image(panorama, filled)

    @staticmethod
    def from_image(panorama: PanoramaArtifact, rgb: np.ndarray) -> "PanoramaBackground":
        """The background of an image ``from_panorama`` made (uint8 [h, w, 3]; the render stage stores it)."""
        return PanoramaBackground(torch.from_numpy(np.ascontiguousarray(rgb)).float() / 255.0,
                                  panorama.pano_from_world.matrix().float(), panorama.median_distance_m)

    def uint8(self) -> np.ndarray:
        """The image as ``from_image`` takes it (exact: its values are a uint8 image / 255)."""
        return np.round(self.rgb.cpu().numpy() * 255).astype(np.uint8)

    def image(self, cam_from_world: Tensor, K: Tensor, width: int, height: int) -> Tensor:
        """[H, W, 3] background of one camera (pixel (i, j) is the ray through (j, i))."""
        dev = cam_from_world.device
        v, u = torch.meshgrid(torch.arange(height, dtype=torch.float32, device=dev),
                              torch.arange(width, dtype=torch.float32, device=dev), indexing="ij")
        pix = torch.stack([u, v, torch.ones_like(u)], -1).reshape(-1, 3)
        rays_in_cam = pix @ torch.linalg.inv(K.float()).T
        rot, trans = cam_from_world[:3, :3].float(), cam_from_world[:3, 3].float()
        pano = self.pano_from_world.to(dev)
        dirs = torch.nn.functional.normalize(rays_in_cam @ rot @ pano[:3, :3].T, dim=-1)  # world -> pano frame
        origin = pano[:3, :3] @ (-rot.T @ trans) + pano[:3, 3]
        od = dirs @ origin
        s = -od + torch.sqrt((od**2 - origin @ origin + self.radius_m**2).clamp_min(0.0))
        theta, phi, _ = angles_from_points(origin + s.clamp_min(0.0)[:, None] * dirs)
        h, w = self.rgb.shape[:2]
        idx = pixel_index(*uv_from_angles(theta, phi, w, h), w, h)
        return self.rgb.to(dev).reshape(-1, 3)[idx].reshape(height, width, 3)
