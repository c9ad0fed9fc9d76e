"""A validated summary of a scene folder, for ``pastel inspect``: cameras
read and converted, every expected file checked for presence."""

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import SceneSource, Sim3
from pastel_core.fileio import dycheck_layout as layout
from pastel_core.scenes.dycheck import open_dycheck
from pastel_core.scenes.source import describe_scene

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class SplitSummary(BaseModel):
    model_config = _FROZEN
    num_frames: int
    width: int = Field(description="Width at the summary's factor.")
    height: int = Field(description="Height at the summary's factor.")
    camera_ids: tuple[int, ...] = Field(description="Distinct physical cameras.")
    static_camera_ids: tuple[int, ...] = Field(description="Cameras whose pose never changes (DyCheck val).")
    time_range: tuple[int, int]
    files_present: dict[str, int] = Field(description="Frames with each kind of file at this factor.")


class SceneSummary(BaseModel):
    model_config = _FROZEN
    source: SceneSource
    factor: int
    fps: float
    world_up: tuple[float, float, float]
    normalized_from_world: Sim3
    near_m: float
    far_m: float
    splits: dict[str, SplitSummary]


def summarize_scene(root: Path, factor: int = 2) -> SceneSummary:
    source = describe_scene(root)
    scene = open_dycheck(Path(source.root), factor)
    splits = {}
    root_p = Path(source.root)
    for name, cams in scene.splits.items():
        present = {
            "rgb": sum(layout.rgb_path(root_p, factor, i).is_file() for i in cams.item_ids),
            "depth": sum(layout.depth_path(root_p, factor, i).is_file() for i in cams.item_ids),
            "dynamic_mask": sum(layout.dynamic_mask_path(root_p, factor, i).is_file() for i in cams.item_ids),
            "covisible": sum(layout.covisible_path(root_p, factor, name, i).is_file() for i in cams.item_ids),
            "unseen": sum(layout.unseen_path(root_p, factor, name, i).is_file() for i in cams.item_ids),
        }
        static = []
        for cid in sorted(set(cams.camera_ids)):
            poses = cams.cam_from_world[[c == cid for c in cams.camera_ids]]
            if len(poses) > 1 and float((poses - poses[0]).abs().max()) < 1e-9:
                static.append(cid)
        splits[name] = SplitSummary(
            num_frames=len(cams.item_ids), width=cams.width, height=cams.height,
            camera_ids=tuple(sorted(set(cams.camera_ids))), static_camera_ids=tuple(static),
            time_range=(min(cams.time_ids, default=0), max(cams.time_ids, default=0)), files_present=present,
        )
    return SceneSummary(
        source=source, factor=factor, fps=scene.fps, world_up=scene.world_up,
        normalized_from_world=scene.normalized_from_world, near_m=scene.near_m, far_m=scene.far_m, splits=splits,
    )
