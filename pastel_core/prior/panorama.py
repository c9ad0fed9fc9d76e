"""``panorama``: a geometric prior from the paper's own representation.

Each invisible pixel's viewing ray is followed into the aggregated panorama:
starting from the sphere of median distance around P^c, the ray's point at
distance rho from P^c is looked up in the panorama, whose stored distance
becomes the next rho (a fixed-point iteration towards the surface the
panorama saw in that direction, ``iterations`` times). The pixel takes the
panorama's colour only where the iteration converged (the ray reaches the
surface stored in that direction, within ``tolerance``): elsewhere the
panorama holds a different surface, one nearer to P^c. Whatever remains is
filled by the ``inpaint`` prior (with its temporal term).
"""

import numpy as np
import torch

from pastel_core.geometry.equirect import angles_from_points, pixel_index, uv_from_angles
from pastel_core.prior.base import PanoramaLookup, PriorInputs
from pastel_core.prior.inpaint import InpaintPrior


def ray_lookup(pano: PanoramaLookup, origins_in_pano: np.ndarray, dirs_in_pano: np.ndarray,
               iterations: int, tolerance: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Colour [N, 3] uint8 and found [N] bool of rays (origins and unit directions in the panorama
    frame). Found: the last step's direction was observed at a distance within ``tolerance``
    (relative) of the ray point's own, i.e. the ray reaches the surface the panorama stores there."""
    height, width = pano.distance_m.shape
    o, d = torch.from_numpy(origins_in_pano), torch.from_numpy(dirs_in_pano)
    dist = torch.from_numpy(pano.distance_m.reshape(-1).astype(np.float64))
    rho = torch.full((len(d),), pano.median_distance_m, dtype=torch.float64)
    od = (o * d).sum(-1)
    oo = (o * o).sum(-1)
    idx = torch.zeros(len(d), dtype=torch.long)
    converged = torch.zeros(len(d), dtype=torch.bool)
    for _ in range(max(1, iterations)):
        s = -od + torch.sqrt((od**2 - oo + rho**2).clamp_min(0.0))  # far root: the camera is inside the sphere
        theta, phi, _ = angles_from_points(o + s.clamp_min(0.0)[:, None] * d)
        u, v = uv_from_angles(theta, phi, width, height)
        idx = pixel_index(u, v, width, height)
        seen = dist[idx] > 0
        converged = seen & ((dist[idx] - rho).abs() <= tolerance * rho)
        rho = torch.where(seen, dist[idx], rho)
    return pano.rgb.reshape(-1, 3)[idx.numpy()], converged.numpy()


class PanoramaPrior:
    name = "panorama"

    def __init__(self, iterations: int = 4, radius_px: int = 3, temporal_weight: float = 0.5) -> None:
        self.iterations = iterations
        self.inpaint = InpaintPrior(radius_px, temporal_weight)

    def fill(self, inputs: PriorInputs) -> np.ndarray:
        geo = inputs.geometry
        if geo is None or geo.panorama is None:
            raise ValueError("the panorama prior needs the views' cameras and the panorama (PriorInputs.geometry)")
        pano = geo.panorama
        rot, trans = pano.pano_from_world[:3, :3], pano.pano_from_world[:3, 3]
        video = np.where(inputs.valid[..., None], inputs.warped, 0.0).astype(np.float32)
        holes = ~inputs.valid
        for t in range(len(video)):
            ys, xs = np.nonzero(holes[t])
            if len(ys) == 0:
                continue
            cam = geo.cam_from_world[t]
            world_from_cam_rot = cam[:3, :3].T
            centre = -world_from_cam_rot @ cam[:3, 3]
            rays = np.linalg.inv(geo.intrinsics[t]) @ np.stack([xs, ys, np.ones_like(xs)]).astype(np.float64)
            dirs = (rot @ world_from_cam_rot @ rays).T
            dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
            origin = np.broadcast_to(rot @ centre + trans, dirs.shape).copy()
            colour, found = ray_lookup(pano, origin, dirs, self.iterations)
            video[t, ys[found], xs[found]] = colour[found].astype(np.float32) / 255.0
            holes[t, ys[found], xs[found]] = False
        return self.inpaint.fill_holes(video, holes)
