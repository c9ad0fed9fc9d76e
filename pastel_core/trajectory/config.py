"""Configuration of the trajectory stage."""

import enum

from pydantic import BaseModel, ConfigDict, Field, model_validator


class TrajectoryMethod(enum.StrEnum):
    PANORAMA = "panorama"  # PASTEL (Sec. 3.2)
    LINEAR = "linear"  # Table 4 "w/o panorama (linear)": straight lines from the first frame
    CARTESIAN_TOPK = "cartesian-topk"  # Table 4: top-K coverage out of random Cartesian trajectories


class SourceSchedule(enum.StrEnum):
    """Which input frame step l shows, and whose camera Eq. 7 interpolates from (``trajectory.plan``)."""

    VIDEO = "video"  # frame round(l (T - 1) / (L - 1)), from that frame's own camera: the video plays from frame 0
    FROM_START = "from-start"  # from c_m's camera; the video plays from c_m's time, back from the last frame
    START = "start"  # every step shows c_m, from c_m's camera (time frozen, "bullet time")


class TrajectoryConfig(BaseModel):
    """Trajectory planning; the angular step alpha comes from the panorama stage."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    method: TrajectoryMethod = Field(TrajectoryMethod.PANORAMA, description="Planner: PASTEL or a Cartesian baseline.")
    num_directions: int = Field(8, ge=1, le=64, description="M evenly spaced directions (paper, Sec. 4.1: M = 8).")
    num_steps: int = Field(49, ge=2, description="L views per trajectory (paper: 49, after TrajectoryCrafter).")
    source_schedule: SourceSchedule = Field(SourceSchedule.FROM_START,
                                            description="Which input frame each step shows, and whose camera it "
                                                        "starts from: from-start (c_m's), video (frame 0's, "
                                                        "the video from its first frame), start (c_m, time frozen).")
    align: bool = Field(True, description="Eq. 7: interpolate from each frame's camera to the target; False: every "
                                          "step jumps to the target (Table 4, 'w/o trajectory alignment').")
    num_random: int = Field(100, ge=1, description="Random candidates of the cartesian-topk baseline (paper: 100).")
    seed: int = Field(0, description="Seed of the cartesian-topk baseline.")
    compare_baselines: bool = Field(True, description="Also plan both baselines and report their coverage.")
    coverage_width_px: int = Field(256, ge=16, description="Width of the [W/2, W] panorama coverage is measured on.")
    coverage_step_stride: int = Field(4, ge=1, description="Measure coverage on every n-th step (and the last).")

    @model_validator(mode="after")
    def _enough_candidates(self) -> "TrajectoryConfig":
        if self.num_random < self.num_directions:
            raise ValueError(f"num_random={self.num_random} but cartesian-topk keeps the top "
                             f"num_directions={self.num_directions}: expected num_random >= num_directions")
        return self
