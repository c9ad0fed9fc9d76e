"""``FitConfig``: the fit stage's settings, which the optimisation loop
(``loop.py``) and the refinement read too."""

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.gaussians.model import DeviceName, RasterBackend


class FitConfig(BaseModel):
    """Fit of the 4D Gaussians to the input frames."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    steps: int = Field(600, ge=1, description="Optimisation steps (one training frame each).")
    num_bases: int = Field(10, ge=1, description="Motion bases K (Shape of Motion: 10).")
    max_dynamic_init: int = Field(4000, ge=0, description="Dynamic Gaussians at initialisation (subsampled).")
    max_gaussians: int = Field(40000, ge=1, description="Budget of Gaussians: the initial static cloud is "
                                                        "thinned to fit it, densification stops at it.")
    init_opacity: float = Field(0.5, gt=0, lt=1, description="Initial opacity.")
    lr_means: float = Field(2e-3, gt=0, description="Position learning rate x scene extent.")
    lr_quats: float = Field(5e-3, gt=0, description="Quaternion learning rate.")
    lr_scales: float = Field(1e-2, gt=0, description="Log-scale learning rate.")
    lr_opacity: float = Field(5e-2, gt=0, description="Opacity-logit learning rate.")
    lr_colors: float = Field(2e-2, gt=0, description="Colour-logit learning rate.")
    lr_motion_logits: float = Field(1e-2, gt=0, description="Motion-coefficient learning rate.")
    lr_bases: float = Field(2e-3, gt=0, description="Motion-basis learning rate (translations x extent).")
    lr_position_final: float = Field(0.1, gt=0, le=1, description="Positions' learning rate at the last step, as a "
                                                                   "fraction of the first (exponential decay, 3DGS).")
    ssim_weight: float = Field(0.2, ge=0, le=1, description="Weight of (1 - SSIM) in the colour loss.")
    depth_weight: float = Field(2.0, ge=0, description="Weight of the depth term.")
    mask_weight: float = Field(0.5, ge=0, description="Weight of the dynamic-mask term.")
    motion_weight: float = Field(0.1, ge=0, description="Weight of the motion-basis acceleration term.")
    rigidity_weight: float = Field(0.0, ge=0, description="Weight of the local-rigidity (isometry) term between "
                                                          "neighbouring dynamic Gaussians.")
    rigidity_neighbours: int = Field(8, ge=1, description="Neighbours per dynamic Gaussian in the rigidity term.")
    densify_every: int = Field(100, ge=1, description="Steps between densifications.")
    densify_from: int = Field(100, ge=0, description="First step that densifies.")
    densify_until: int = Field(450, ge=0, description="No densification from this step on.")
    grad_threshold: float = Field(2e-4, gt=0, description="Screen-space gradient that triggers clone/split.")
    dense_fraction: float = Field(0.01, gt=0, description="Clone below, split above this fraction of the extent.")
    min_opacity: float = Field(0.005, gt=0, lt=1, description="Prune below this opacity.")
    background: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="Background colour.")
    seed: int = Field(0, description="Seed of frame order, initialisation and densification.")
    backend: RasterBackend = Field("auto", description="Rasterizer backend: auto (gsplat on CUDA, fused on CPU) | "
                                                       "fused | torch | gsplat.")
    device: DeviceName = Field("auto", description="auto (CUDA when available) | cpu | cuda[:N].")
