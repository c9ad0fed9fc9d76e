"""The trajectory stage: plan M trajectories (PASTEL or a baseline), measure
their coverage against the other planners, draw the figures."""

import math
import time

import numpy as np
import torch
from torch import Tensor

from pastel_core.artifacts.models import MediaType, SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.trajectory import CoverageReport, TrajectoryArtifact, TrajectoryRecord
from pastel_core.errors import naming_scene
from pastel_core.fileio.images import read_png, write_png
from pastel_core.fileio.store import ArtifactStore
from pastel_core.geometry.equirect import angles_from_points, uv_from_angles
from pastel_core.geometry.se3 import camera_centers, se3_inverse, transform_points
from pastel_core.panorama.stage import load_hulls
from pastel_core.trajectory.baselines import plan_linear, random_cartesian
from pastel_core.trajectory.config import TrajectoryConfig, TrajectoryMethod
from pastel_core.trajectory.coverage import (
    CoverageProxy,
    coverage_proxy,
    coverage_report,
    seen_by_cameras,
    steps_for_coverage,
)
from pastel_core.trajectory.plan import PanoramaGeometry, PlannedTrajectory, plan_panorama
from pastel_core.viz.panorama_figure import TrajectoryOverlay, panorama_coverage_figure, panorama_rgb_figure
from pastel_core.viz.top_view import top_view_figure


def panorama_geometry(panorama: PanoramaArtifact, store: ArtifactStore) -> PanoramaGeometry:
    return PanoramaGeometry(
        centre_in_world=torch.tensor(panorama.centre_in_world, dtype=torch.float64),
        pano_from_world=panorama.pano_from_world.matrix(),
        world_up=torch.tensor(panorama.world_up, dtype=torch.float64),
        width=panorama.width_px, height=panorama.height_px, alpha_rad=math.radians(panorama.alpha_deg),
        median_distance_m=panorama.median_distance_m, hulls=load_hulls(panorama, store),
    )


class _Planner:
    """Plans and measures one scene's trajectories with any method."""

    def __init__(self, cam_from_world: Tensor, K: Tensor, width: int, height: int, geo: PanoramaGeometry,
                 proxy: CoverageProxy, cfg: TrajectoryConfig) -> None:
        self.cam_from_world, self.K, self.width, self.height = cam_from_world, K, width, height
        self.geo, self.proxy, self.cfg = geo, proxy, cfg

    def seen(self, plan: PlannedTrajectory) -> Tensor:
        steps = steps_for_coverage(len(plan.source_frames), self.cfg.coverage_step_stride)
        return seen_by_cameras(self.proxy, plan.cam_from_world[steps], self.K[plan.intrinsics_frame],
                               self.width, self.height)

    def plan(self, method: TrajectoryMethod) -> list[PlannedTrajectory]:
        cfg = self.cfg
        if method is TrajectoryMethod.PANORAMA:
            return plan_panorama(self.cam_from_world, self.geo, cfg.num_directions, cfg.num_steps, cfg.source_schedule,
                                cfg.align)
        if method is TrajectoryMethod.LINEAR:
            return plan_linear(self.cam_from_world, self.geo, cfg.num_directions, cfg.num_steps, cfg.source_schedule)
        candidates = random_cartesian(self.cam_from_world, self.geo, cfg.num_random, cfg.num_steps,
                                      cfg.source_schedule, cfg.seed)
        weight = self.proxy.solid_angle
        gains = [float(weight[self.seen(c) & ~self.proxy.observed].sum()) for c in candidates]
        order = sorted(range(len(candidates)), key=lambda i: (-gains[i], i))
        return [candidates[i] for i in order[: cfg.num_directions]]

    def coverage(self, plans: list[PlannedTrajectory]) -> tuple[CoverageReport, Tensor]:
        seen = [self.seen(p) for p in plans]
        union_new = torch.stack(seen).any(0) & ~self.proxy.observed
        return coverage_report(self.proxy, seen), union_new


def _look_uv(poses: Tensor, geo: PanoramaGeometry) -> np.ndarray:
    """Panorama (u, v) of each camera's optical-axis direction."""
    forward_in_pano = poses[:, 2, :3] @ geo.pano_from_world[:3, :3].T
    theta, phi, _ = angles_from_points(forward_in_pano)
    u, v = uv_from_angles(theta, phi, geo.width, geo.height)
    return torch.stack([u, v], -1).numpy()


def _start_uv(plan: PlannedTrajectory, geo: PanoramaGeometry) -> tuple[float, float] | None:
    if plan.start_frame is None or math.isnan(plan.direction_uv[0]):
        return None
    hull = geo.hulls[plan.start_frame]
    score = (hull[:, 0] - geo.width / 2) * plan.direction_uv[0] + (hull[:, 1] - geo.height / 2) * plan.direction_uv[1]
    col, row = hull[int(np.argmax(score))]
    return float(col) + 0.5, float(row) + 0.5


def _figures(store: ArtifactStore, panorama: PanoramaArtifact, geo: PanoramaGeometry, plans: list[PlannedTrajectory],
             union_new: Tensor, proxy: CoverageProxy, cam_from_world: Tensor, method: str) -> dict:
    overlays = [TrajectoryOverlay(direction_uv=p.direction_uv if not math.isnan(p.direction_uv[0]) else (0.0, 0.0),
                                  start_uv=_start_uv(p, geo), track_uv=_look_uv(p.cam_from_world, geo),
                                  label=f"m={i + 1}") for i, p in enumerate(plans)]
    pano_rgb = read_png(store.verify(panorama.rgb))
    count = store.get_array(panorama.frame_count)
    title = f"{method}: {len(plans)} trajectories, alpha {panorama.alpha_deg:g} deg"
    rgb_fig = panorama_rgb_figure(pano_rgb, [h for h in geo.hulls if len(h)], overlays, title=title)
    cov_fig = panorama_coverage_figure(count, union_new.reshape(proxy.height, proxy.width).numpy(), overlays,
                                       title=title)
    pano_T = geo.pano_from_world

    def xy(points_in_world: Tensor) -> np.ndarray:
        return transform_points(pano_T, points_in_world)[..., :2].numpy()

    forward = (cam_from_world[:, 2, :3] @ pano_T[:3, :3].T)[:, :2].numpy()
    observed = proxy.observed
    scene_xy = transform_points(pano_T, proxy.points_in_world[observed])[:, :2].numpy()
    top = top_view_figure(xy(camera_centers(cam_from_world)), forward,
                          [xy(camera_centers(p.cam_from_world)) for p in plans],
                          [o.label for o in overlays], (0.0, 0.0), title=title, extra_points_xy=scene_xy)
    return {name: store.put_file(MediaType.PNG, lambda path, im=image: write_png(path, im), f"figure: {name}")
            for name, image in (("panorama", rgb_fig), ("coverage", cov_fig), ("top_view", top))}


def trajectory_stage(scene: SceneArtifact, panorama: PanoramaArtifact, cfg: TrajectoryConfig,
                     store: ArtifactStore) -> TrajectoryArtifact:
    train = scene.splits["train"]
    cam_from_world = torch.from_numpy(store.get_array(train.cam_from_world))
    K = torch.from_numpy(store.get_array(train.intrinsics))
    geo = panorama_geometry(panorama, store)
    proxy = coverage_proxy(store.get_array(panorama.distance_m), store.get_array(panorama.frame_count),
                           se3_inverse(geo.pano_from_world), geo.median_distance_m, cfg.coverage_width_px)
    planner = _Planner(cam_from_world, K, train.width, train.height, geo, proxy, cfg)
    start = time.perf_counter()
    with naming_scene(scene.source.name):
        plans = planner.plan(cfg.method)
        planning_seconds = time.perf_counter() - start
        coverage, union_new = planner.coverage(plans)
        baselines = {}
        if cfg.compare_baselines:
            for other in TrajectoryMethod:
                if other is not cfg.method:
                    baselines[other.value] = planner.coverage(planner.plan(other))[0]
    records = []
    for i, p in enumerate(plans):
        K_steps = K[p.intrinsics_frame].expand(len(p.source_frames), 3, 3).contiguous()
        records.append(TrajectoryRecord(
            index=i, direction_uv=None if math.isnan(p.direction_uv[0]) else p.direction_uv,
            start_frame=p.start_frame, source_frames=p.source_frames,
            cam_from_world=store.put_array(p.cam_from_world.numpy(), "cam_from_world float64 [L, 4, 4], OpenCV"),
            intrinsics=store.put_array(K_steps.numpy(), "K float64 [L, 3, 3]"),
            width_px=train.width, height_px=train.height))
    return TrajectoryArtifact(
        method=cfg.method.value, centre_in_world=panorama.centre_in_world, alpha_deg=panorama.alpha_deg,
        trajectories=tuple(records), coverage=coverage, baseline_coverage=baselines,
        planning_seconds=planning_seconds,
        figures=_figures(store, panorama, geo, plans, union_new, proxy, cam_from_world, cfg.method.value),
    )
