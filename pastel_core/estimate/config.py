"""The estimate stage's settings (docs/inputs.md)."""

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.estimate.depth import PlaneSweepConfig
from pastel_core.estimate.focal import FocalCheckConfig
from pastel_core.estimate.poses import ColmapConfig
from pastel_core.stages import NOT_IN_CACHE_KEY


class EstimateConfig(BaseModel):
    """Backends of the estimate stage (docs/inputs.md)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    poses: Literal["auto", "dataset", "colmap"] = Field(
        "auto", description="Camera poses: the dataset's (auto, when it has them) or pycolmap SfM.")
    dynamic_mask: Literal["auto", "dataset", "flow", "none"] = Field(
        "auto", description="Dynamic masks: the dataset's (auto, when present), flow vs camera motion, or none.")
    depth: Literal["auto", "dataset", "planesweep", "learned"] = Field(
        "auto", description="Training depth: the dataset's (auto, when present), a plane sweep over "
                            "neighbouring frames filled with the SfM points, or a learned monocular model "
                            "(depth_model_dir) aligned to the SfM points.")
    depth_model_dir: Path | None = Field(None, json_schema_extra=NOT_IN_CACHE_KEY,
                                         description="Local transformers depth model (save_pretrained folder: "
                                                     "config.json, model.safetensors); in the cache key by "
                                                     "content.")
    flow: Literal["dis", "raft"] = Field("dis", description="Optical flow backend of the dynamic masks.")
    weights_dir: Path | None = Field(None, json_schema_extra=NOT_IN_CACHE_KEY,
                                     description="Folder of local model weights for learned backends (RAFT: "
                                                 "raft_large_C_T_SKHT_V2-ff5fadd5.pth); the files read are in "
                                                 "the cache key by content.")
    mask_gaps: tuple[int, ...] = Field((2, 4), description="Frame gaps the masks compare flow over, both ways.")
    mask_tau_px: float = Field(0.5, gt=0, description="Flow residual (px) below which a pixel is static.")
    mask_tau_rel: float = Field(0.05, ge=0, description="... or below this fraction of the camera-motion flow.")
    mask_depth_tolerance: float = Field(0.0, ge=0, description="The masks' residual is to the flows of a static "
                                                               "point with depth within this factor (1 + e) of "
                                                               "the dataset's depth.")
    mask_estimated_depth_tolerance: float = Field(1.0, ge=0, description="... of estimated depth (plane sweep, "
                                                                         "learned, constant), wrong on moving "
                                                                         "objects.")
    mask_segment_fraction: float = Field(0.3, ge=0, le=1, description="Depth segments with at least this "
                                                                      "fraction of moving pixels are moving "
                                                                      "(0 = a closing instead); not with "
                                                                      "plane-sweep depth, whose segments leak.")
    mask_track_window: int = Field(8, ge=0, description="With estimated depth, the per-frame masks are pooled "
                                                        "along each pixel's flow track through up to this many "
                                                        "frames each way (mask_tracks.py; 0 = not pooled).")
    mask_track_fraction: float = Field(0.3, gt=0, le=1, description="... and a pixel is moving when at least "
                                                                    "this fraction of its track's frames hold it "
                                                                    "moving.")
    mask_colour_segment_scale: float = Field(25.0, ge=0, description="... then each colour segment of this "
                                                                     "Felzenszwalb scale takes its pixels' "
                                                                     "majority label (0 = not snapped).")
    mask_rounds: int = Field(2, ge=1, le=5, description="Rounds of SfM, depth and masks when all three are "
                                                        "estimated: from the second on, SfM keeps its features "
                                                        "off the previous round's moving regions.")
    mask_sfm_margin_px: int = Field(3, ge=0, description="The moving regions grow by this many pixels before "
                                                         "they mask SfM's features.")
    mask_rounds_stop_iou: float = Field(0.9, gt=0, le=1, description="Rounds stop early once the masks agree "
                                                                     "with the previous round's this well "
                                                                     "(IoU) and SfM registered the same frames.")
    colmap: ColmapConfig = Field(ColmapConfig(), description="pycolmap structure from motion.")
    focal_check: FocalCheckConfig = Field(FocalCheckConfig(), description="Checks of a self-calibrated focal "
                                                                          "length (focal.py).")
    static_camera_deg: float = Field(1.0, ge=0, description="With the rotation-only fallback, a clip whose views "
                                                            "turn less than this is a static camera: an error.")
    rotation_fallback: bool = Field(True, description="When SfM cannot register the clip, model a camera that "
                                                      "only rotates (chained homographies, constant depth).")
    rotation_max_parallax: float = Field(0.005, gt=0, description="... only when the clip's parallax (rotation.py: "
                                                                  "static matches against their best homography, "
                                                                  "frames 1 to 8 apart) stays under this fraction "
                                                                  "of the longer image side: a camera that only "
                                                                  "turns (1 = not tested).")
    planesweep: PlaneSweepConfig = Field(PlaneSweepConfig(), description="Plane-sweep multi-view depth.")
    self_check: bool = Field(True, description="Measure the residual flow of estimated cameras and depth "
                                               "(selfcheck.py) and flag cameras not to be trusted.")
    self_check_max_relative: float = Field(0.005, gt=0, le=1, description="Median residual flow, as a fraction "
                                                                          "of the longer image side, above which "
                                                                          "the cameras are not trusted.")
    self_check_min_used: float = Field(0.3, ge=0, le=1, description="Fraction of the pixels the residual must be "
                                                                    "measured on (static, consistent flow) for the "
                                                                    "cameras to be trusted.")

    def model_files(self) -> dict[str, Path | None]:
        """The local model files the stage reads with these settings (their content is in the cache key)."""
        from pastel_core.estimate.flow import RAFT_CHECKPOINT

        files: dict[str, Path | None] = {}
        if self.depth == "learned":
            files["depth_model"] = self.depth_model_dir
        if self.flow == "raft":
            files["raft"] = Path(self.weights_dir) / RAFT_CHECKPOINT if self.weights_dir else None
        return files
