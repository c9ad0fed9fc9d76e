"""Ray casting of a synthetic scene: colour, z-depth, object index and the
hit point in the object's own frame, for one pinhole camera at one time.

Rays are cast through pixel centres (pastel convention) with directions
scaled to ``z_cam = 1``, so the ray parameter of a hit is its z-depth.
Colour is diffuse: ``albedo (ambient + key max(0, n.l) + fill max(0, n.l'))``,
view independent, no shadows. With ``supersample = s`` the colour averages
``s x s`` sub-pixel rays; depth, index and hit point come from the centre ray.

A static camera renders the static part of the scene (room and static
objects) once; each time step then only casts the moving objects, inside the
pixel box their bounding spheres can cover, and composites by depth.
"""

from dataclasses import dataclass

import torch
from jaxtyping import Bool, Float, Int
from torch import Tensor

from pastel_core.geometry.camera import project, ray_directions
from pastel_core.geometry.se3 import se3_inverse, transform_points
from pastel_core.synth.scene import SynthScene
from pastel_core.synth.shapes import (
    ShapeKind,
    intersect_boxes,
    intersect_room,
    intersect_spheres,
    normals_in_object,
    room_face,
)
from pastel_core.synth.textures import albedo

_F32 = torch.float32


@dataclass(frozen=True)
class ViewRender:
    """One rendered view at 1x of its camera's ``K``."""

    rgb: Float[Tensor, "H W 3"]  # [0, 1]
    depth_m: Float[Tensor, "H W"]  # z-depth, > 0 everywhere (the room is closed)
    object_index: Int[Tensor, "H W"]  # 0 = room, 1..K objects
    points_in_object: Float[Tensor, "H W 3"]  # hit point in its object's frame, metres
    moving: Bool[Tensor, "H W"]  # pixel shows a moving object


@dataclass
class _Layer:
    t_m: Float[Tensor, " N"]
    object_index: Int[Tensor, " N"]
    points_in_object: Float[Tensor, "N 3"] | None
    rgb: Float[Tensor, "N 3"] | None


class SceneShader:
    """Scene constants as float32 tensors, and the per-time object poses."""

    def __init__(self, scene: SynthScene) -> None:
        self.scene = scene
        self.kinds = scene.kinds()
        self.half_extent_m = scene.half_extents_m()
        self.moving = scene.moving()
        self.materials = scene.material_table()
        low, high = scene.room_bounds_m()
        self.room_min_m, self.room_max_m = low.to(_F32), high.to(_F32)
        self.light_dirs = torch.tensor([scene.key_light_dir, scene.fill_light_dir], dtype=_F32).T  # [3, 2]
        self.light_strengths = torch.tensor([scene.key_strength, scene.fill_strength], dtype=_F32)
        self._poses: dict[int, tuple[Tensor, Tensor]] = {}

    def poses(self, time_id: int) -> tuple[Float[Tensor, "K 4 4"], Float[Tensor, "K 4 4"]]:
        """``(object_from_world, world_from_object)`` of every object, float32."""
        if time_id not in self._poses:
            world_from_object = self.scene.world_from_object(torch.arange(self.scene.num_frames))  # [T, K, 4, 4]
            object_from_world = se3_inverse(world_from_object).to(_F32)
            self._poses = {
                t: (object_from_world[t], world_from_object[t].to(_F32)) for t in range(self.scene.num_frames)
            }
            if time_id not in self._poses:
                raise ValueError(f"time_id={time_id} but the scene has frames 0..{self.scene.num_frames - 1}")
        return self._poses[time_id]

    def cast(
        self,
        origin: Float[Tensor, "3"],
        dirs: Float[Tensor, "N 3"],
        object_from_world: Float[Tensor, "K 4 4"],
        world_from_object: Float[Tensor, "K 4 4"],
        moving: bool,
    ) -> tuple[Float[Tensor, " N"], Int[Tensor, " N"]]:
        """Nearest hit among the static (room included) or the moving objects."""
        best_t = torch.full((dirs.shape[0],), float("inf"))
        best_i = torch.full((dirs.shape[0],), -1, dtype=torch.long)
        if not moving:
            best_t = intersect_room(origin, dirs, self.room_min_m, self.room_max_m)
            best_i = torch.zeros_like(best_i)
        chosen = self.moving if moving else ~self.moving
        for kind in (ShapeKind.SPHERE, ShapeKind.BOX):
            ids = torch.nonzero(chosen & (self.kinds == kind)).flatten()
            if len(ids) == 0:
                continue
            if kind == ShapeKind.SPHERE:
                t = intersect_spheres(origin, dirs, world_from_object[ids, :3, 3], self.half_extent_m[ids, 0])
            else:
                t = intersect_boxes(origin, dirs, object_from_world[ids], self.half_extent_m[ids])
            t_min, arg = t.min(0)
            closer = t_min < best_t
            best_t = torch.where(closer, t_min, best_t)
            best_i = torch.where(closer, ids[arg], best_i)
        return best_t, best_i

    def surface(
        self,
        origin: Float[Tensor, "3"],
        dirs: Float[Tensor, "N 3"],
        t_m: Float[Tensor, " N"],
        index: Int[Tensor, " N"],
        object_from_world: Float[Tensor, "K 4 4"],
    ) -> Float[Tensor, "N 3"]:
        """Hit points in each hit object's own frame."""
        points_in_world = origin + t_m[:, None] * dirs
        transform = object_from_world[index]  # [N, 4, 4]
        return transform_points(transform, points_in_world[:, None, :])[:, 0, :]

    def shade(
        self,
        points_in_object: Float[Tensor, "N 3"],
        index: Int[Tensor, " N"],
        world_from_object: Float[Tensor, "K 4 4"],
        octaves: int,
    ) -> Float[Tensor, "N 3"]:
        """Diffuse colour of hit points (view independent)."""
        kinds = self.kinds[index]
        normal_in_object = normals_in_object(points_in_object, kinds, self.half_extent_m[index])
        normal_in_world = torch.einsum("nij,nj->ni", world_from_object[index, :3, :3], normal_in_object)
        material = torch.where(index == 0, room_face(points_in_object, self.half_extent_m[0]), index + 5)
        base = albedo(points_in_object, material, self.materials, self.scene.lattice, octaves)
        cosines = (normal_in_world @ self.light_dirs).clamp_min_(0.0)  # [N, 2]: key, fill
        light = (cosines @ self.light_strengths).add_(self.scene.ambient)
        return base.mul_(light[:, None]).clamp_(0.0, 1.0)


def _moving_pixel_box(
    shader: SceneShader,
    cam_from_world: Float[Tensor, "4 4"],
    K: Float[Tensor, "3 3"],
    world_from_object: Float[Tensor, "K 4 4"],
    width: int,
    height: int,
) -> tuple[int, int, int, int] | None:
    """Pixel rectangle ``(u0, u1, v0, v1)`` (end exclusive) that the moving
    objects' bounding spheres can cover; None if they are all out of view."""
    ids = torch.nonzero(shader.moving).flatten()
    if len(ids) == 0:
        return None
    centres_in_world = world_from_object[ids, :3, 3]  # [M, 3]
    centres = transform_points(cam_from_world.to(_F32), centres_in_world[None])[0]
    half = shader.half_extent_m[ids]
    is_sphere = shader.kinds[ids] == ShapeKind.SPHERE
    radii = torch.where(is_sphere, half[:, 0], half.norm(dim=-1)) * 1.01 + 1e-3
    boxes = []
    for (x, y, z), r in zip(centres.tolist(), radii.tolist(), strict=True):
        if z + r <= 0.0:
            continue  # wholly behind the camera
        if z - r <= 1e-3:
            return 0, width, 0, height  # straddles the camera plane: no cheap bound
        corners = torch.tensor(
            [[x + sx * r, y + sy * r, z + sz * r] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        )
        # The sphere lies inside its bounding cube, so inside the cube's projection.
        uv, _ = project(corners.to(K.dtype), K)
        boxes.append(
            (
                uv[:, 0].min().item(),
                uv[:, 0].max().item(),
                uv[:, 1].min().item(),
                uv[:, 1].max().item(),
            )
        )
    if not boxes:
        return None
    u0 = max(0, int(min(b[0] for b in boxes)) - 1)
    u1 = min(width, int(max(b[1] for b in boxes)) + 2)
    v0 = max(0, int(min(b[2] for b in boxes)) - 1)
    v1 = min(height, int(max(b[3] for b in boxes)) + 2)
    return (u0, u1, v0, v1) if u0 < u1 and v0 < v1 else None


class CameraRays:
    """Camera-frame ray directions (``z = 1``) of a pinhole image: the pixel
    centres, then ``s x s`` sub-pixel colour samples when ``supersample = s > 1``.
    Shared by every camera with the same intrinsics and size."""

    def __init__(self, K: Float[Tensor, "3 3"], width: int, height: int, supersample: int) -> None:
        if supersample < 1:
            raise ValueError(f"supersample={supersample} but expected >= 1")
        self.K, self.width, self.height = K, width, height
        offsets = [(i + 0.5) / supersample - 0.5 for i in range(supersample)]
        shifts = [(0.0, 0.0)] + ([(dx, dy) for dy in offsets for dx in offsets] if supersample > 1 else [])
        self.rays_in_cam: list[Float[Tensor, "N 3"]] = []
        for dx, dy in shifts:
            K_shift = K.clone()
            K_shift[0, 2] -= dx  # pixel (u, v) of K_shift is pixel (u + dx, v + dy) of K
            K_shift[1, 2] -= dy
            self.rays_in_cam.append(ray_directions(K_shift, height, width).reshape(-1, 3).to(_F32))
        #: Indices of the ray sets whose colours are averaged.
        self.colour_sets = list(range(1, len(shifts))) if supersample > 1 else [0]


class ViewRenderer:
    """Renders one camera at any time step; the static layer is cached, so a
    static camera pays for the room only once."""

    def __init__(
        self,
        shader: SceneShader,
        cam_from_world: Float[Tensor, "4 4"],
        rays: CameraRays,
        *,
        octaves: int,
        chunk_rays: int,
        colour: bool = True,
    ) -> None:
        self.shader, self.width, self.height = shader, rays.width, rays.height
        self.cam_from_world, self.K = cam_from_world, rays.K
        self.octaves, self.chunk_rays, self.colour = octaves, chunk_rays, colour
        world_from_cam = se3_inverse(cam_from_world)
        self.origin = world_from_cam[:3, 3].to(_F32)
        rot_cam_from_world = cam_from_world[:3, :3].to(_F32)
        # d_world = R_world_from_cam d_cam, i.e. rows: d_cam @ R_cam_from_world.
        self.ray_sets = [rays_in_cam @ rot_cam_from_world for rays_in_cam in rays.rays_in_cam]
        self.colour_sets = rays.colour_sets
        self._static: list[_Layer] | None = None

    def _layer(
        self,
        dirs: Float[Tensor, "N 3"],
        poses: tuple[Float[Tensor, "K 4 4"], Float[Tensor, "K 4 4"]],
        moving: bool,
        points: bool,
        rgb: bool,
    ) -> _Layer:
        """Cast ``dirs`` against the static or the moving objects, in chunks."""
        object_from_world, world_from_object = poses
        parts = []
        for start in range(0, dirs.shape[0], self.chunk_rays):
            chunk = dirs[start : start + self.chunk_rays]
            t, idx = self.shader.cast(self.origin, chunk, object_from_world, world_from_object, moving)
            pts = col = None
            if points or rgb:
                hit = idx >= 0
                every = bool(hit.all())  # the static layer always hits the closed room
                sub_dirs, sub_t, sub_idx = (chunk, t, idx) if every else (chunk[hit], t[hit], idx[hit])
                sub_pts = self.shader.surface(self.origin, sub_dirs, sub_t, sub_idx, object_from_world)
                pts = sub_pts if every else torch.zeros(chunk.shape[0], 3).index_put_((hit,), sub_pts)
                if rgb:
                    sub_col = self.shader.shade(sub_pts, sub_idx, world_from_object, self.octaves)
                    col = sub_col if every else torch.zeros(chunk.shape[0], 3).index_put_((hit,), sub_col)
            parts.append(_Layer(t, idx, pts, col))

        def cat(field: str) -> Tensor | None:
            values = [getattr(part, field) for part in parts]
            return None if values[0] is None else torch.cat(values)

        return _Layer(cat("t_m"), cat("object_index"), cat("points_in_object"), cat("rgb"))

    def _static_layers(self) -> list[_Layer]:
        if self._static is None:
            poses = self.shader.poses(0)  # static poses do not depend on time
            self._static = [
                self._layer(dirs, poses, False, points=(i == 0), rgb=self.colour and i in self.colour_sets)
                for i, dirs in enumerate(self.ray_sets)
            ]
        return self._static

    def static_geometry(self) -> tuple[Int[Tensor, "H W"], Float[Tensor, "H W 3"]]:
        """Object index and object-frame hit point of the static scene alone."""
        centre = self._static_layers()[0]
        index = centre.object_index.reshape(self.height, self.width)
        return index, centre.points_in_object.reshape(self.height, self.width, 3)

    def render(self, time_id: int) -> ViewRender:
        """Render at integer time ``time_id``; ``rgb`` is zeros if ``colour`` is off."""
        static = self._static_layers()
        poses = self.shader.poses(time_id)
        box = _moving_pixel_box(self.shader, self.cam_from_world, self.K, poses[1], self.width, self.height)
        layers = []
        for i, dirs in enumerate(self.ray_sets):
            base = static[i]
            layer = _Layer(
                base.t_m.clone(),
                base.object_index.clone(),
                None if base.points_in_object is None else base.points_in_object.clone(),
                None if base.rgb is None else base.rgb.clone(),
            )
            if box is not None:
                u0, u1, v0, v1 = box
                pix = (torch.arange(v0, v1)[:, None] * self.width + torch.arange(u0, u1)[None, :]).flatten()
                sub = self._layer(
                    dirs[pix],
                    poses,
                    True,
                    points=(i == 0),
                    rgb=self.colour and i in self.colour_sets,
                )
                closer = sub.t_m < layer.t_m[pix]
                sel = pix[closer]
                layer.t_m[sel] = sub.t_m[closer]
                layer.object_index[sel] = sub.object_index[closer]
                if layer.points_in_object is not None:
                    layer.points_in_object[sel] = sub.points_in_object[closer]
                if layer.rgb is not None:
                    layer.rgb[sel] = sub.rgb[closer]
            layers.append(layer)
        shape = (self.height, self.width)
        centre = layers[0]
        if self.colour:
            rgb = torch.stack([layers[i].rgb for i in self.colour_sets]).mean(0).reshape(*shape, 3)
        else:
            rgb = torch.zeros(*shape, 3)
        index = centre.object_index.reshape(shape)
        return ViewRender(
            rgb=rgb,
            depth_m=centre.t_m.reshape(shape),
            object_index=index,
            points_in_object=centre.points_in_object.reshape(*shape, 3),
            moving=self.shader.moving[index],
        )
