"""Where a training step's time goes, measured inside the real fit and refine loops.

``profile_steps()`` wraps, for as long as it is entered, the functions one step of
``fit.loop.optimise`` calls (the wrappers only read ``time.perf_counter``; they change no
result), and adds their times up per loop, by phase:

- ``data``: building the step's view (``views(i)``: frames and masks from the store);
- ``projection``: the motion bases at time t (``GaussianScene.at_time``), the 3D covariances and
  the projection to the screen, forward and backward;
- ``binning``: the depth order and the (Gaussian, tile) lists (the fused backend's forward
  minus its compositing kernel);
- ``compositing``: the fused compositing kernel forward, and the whole backward of the fused
  compositor (kernel, pair-gradient scatter and the array glue around them);
- ``loss``: the loss terms (colour L1 and SSIM, depth, mask, motion), forward and backward;
- ``optimizer``: Adam's step;
- ``densification``: the screen-gradient statistics of every step and the clone / split /
  prune passes;
- ``other``: the rest of the loop (Python per step, the learning-rate schedule, the loss log,
  the raster entry point's checks and background).

The backward is split by time stamps: it starts when the step's loss is built, its loss part
ends when the gradient reaches the rendered image (a tensor hook), the compositor's backward is
timed by itself, and what remains until Adam's step is the projection's. It covers the CPU
``fused`` backend: with another backend binning and compositing are counted as ``other``.
"""

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from unittest import mock

import torch

import pastel_core.fit.stage as fit_stage_module
import pastel_core.refine.stage as refine_stage_module
from pastel_core.fit import loop
from pastel_core.gaussians import densify, model
from pastel_core.gaussians.rasterize import fused, fused_autograd, render

PHASES = ("data", "projection", "binning", "compositing", "loss", "optimizer", "densification", "other")
RASTER = ("projection", "binning", "compositing")


@dataclass
class LoopProfile:
    """The summed phase times of one loop (``fit`` or ``refine``)."""

    steps: int = 0
    seconds: float = 0.0
    phases: dict[str, float] = field(default_factory=lambda: dict.fromkeys(PHASES, 0.0))

    def as_json(self) -> dict:
        shares = {k: v / self.seconds for k, v in self.phases.items()} if self.seconds else {}
        return {"steps": self.steps, "seconds": self.seconds,
                "ms_per_step": {k: 1e3 * v / max(self.steps, 1) for k, v in self.phases.items()},
                "share": shares,
                "outside_rasterization_share": (1.0 - sum(shares.get(k, 0.0) for k in RASTER)) if shares else None}


class StepProfile:
    """Per-loop phase times; one loop is active at a time (the stages run one after the other)."""

    def __init__(self) -> None:
        self.loops: dict[str, LoopProfile] = {}
        self._loop: LoopProfile | None = None
        self._backward_start = 0.0
        self._rgb_reached = 0.0
        self._composite_backward = 0.0
        self._raster_rest = 0.0  # the raster entry point's own time outside its phases (checks, background)

    def _raster_seconds(self) -> float:
        return sum(self._loop.phases[k] for k in RASTER) if self._loop is not None else 0.0

    def add(self, phase: str, seconds: float) -> None:
        if self._loop is not None:
            self._loop.phases[phase] += seconds

    @contextlib.contextmanager
    def timed(self, phase: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.add(phase, time.perf_counter() - start)

    def _optimise(self, name: str, original):
        def run(scene, views, cfg, options, **kwargs):
            def timed_views(i):
                with self.timed("data"):
                    return views(i)

            self._loop = self.loops.setdefault(name, LoopProfile())
            start = time.perf_counter()
            try:
                return original(scene, timed_views, cfg, options, **kwargs)
            finally:
                self._loop.seconds += time.perf_counter() - start
                assigned = sum(v for k, v in self._loop.phases.items() if k != "other")
                self._loop.phases["other"] = self._loop.seconds - assigned
                self._loop = None
        return run

    def _wrap_timed(self, phase: str, original):
        def run(*args, **kwargs):
            with self.timed(phase):
                return original(*args, **kwargs)
        return run

    def _view_loss(self, original):
        def run(scene, view, cfg, width, height, *args, **kwargs):
            start = time.perf_counter()
            raster_before = self._raster_seconds()
            result = original(scene, view, cfg, width, height, *args, **kwargs)
            if self._loop is not None:
                self._loop.steps += 1
                raster = self._raster_seconds() - raster_before
                self._loop.phases["loss"] += time.perf_counter() - start - raster - self._raster_rest
                self._raster_rest = 0.0
            self._backward_start = time.perf_counter()
            self._rgb_reached = 0.0
            self._composite_backward = 0.0
            return result
        return run

    def _rasterize(self, original):
        def run(*args, **kwargs):
            start = time.perf_counter()
            before = self._raster_seconds()
            out = original(*args, **kwargs)
            if self._loop is not None:
                self._raster_rest = time.perf_counter() - start - (self._raster_seconds() - before)
                if out.rgb.requires_grad:
                    out.rgb.register_hook(self._reached_rgb)
            return out
        return run

    def _reached_rgb(self, grad):
        self._rgb_reached = time.perf_counter()
        return grad

    def _fused_forward(self, original):
        def run(ctx, *args):
            start = time.perf_counter()
            kernel_before = self._loop.phases["compositing"] if self._loop else 0.0
            result = original(ctx, *args)
            if self._loop is not None:
                kernel = self._loop.phases["compositing"] - kernel_before
                self._loop.phases["binning"] += time.perf_counter() - start - kernel
            return result
        return run

    def _fused_backward(self, original):
        def run(ctx, *grads):
            start = time.perf_counter()
            result = original(ctx, *grads)
            self._composite_backward = time.perf_counter() - start
            self.add("compositing", self._composite_backward)
            return result
        return run

    def _adam_step(self, original):
        def run(optimizer, *args, **kwargs):
            start = time.perf_counter()
            if self._loop is not None and self._rgb_reached:
                self.add("loss", self._rgb_reached - self._backward_start)
                self.add("projection", start - self._rgb_reached - self._composite_backward)
                self._rgb_reached = 0.0
            result = original(optimizer, *args, **kwargs)
            self.add("optimizer", time.perf_counter() - start)
            return result
        return run


@contextlib.contextmanager
def profile_steps() -> Iterator[StepProfile]:
    """Inside, every fit and refine loop of this process records its phase times in the yielded profile."""
    prof = StepProfile()
    at_time, adam_step = model.GaussianScene.at_time, torch.optim.Adam.step
    fused_forward, fused_backward = fused_autograd._Fused.forward, fused_autograd._Fused.backward
    patches = [
        mock.patch.object(fit_stage_module, "optimise", prof._optimise("fit", fit_stage_module.optimise)),
        mock.patch.object(refine_stage_module, "optimise", prof._optimise("refine", refine_stage_module.optimise)),
        mock.patch.object(loop, "view_loss", prof._view_loss(loop.view_loss)),
        mock.patch.object(loop, "rasterize", prof._rasterize(loop.rasterize)),
        mock.patch.object(loop, "densify_set", prof._wrap_timed("densification", loop.densify_set)),
        mock.patch.object(densify.GradStats, "add", prof._wrap_timed("densification", densify.GradStats.add)),
        mock.patch.object(model.GaussianScene, "at_time", prof._wrap_timed("projection", at_time)),
        mock.patch.object(render, "covariance", prof._wrap_timed("projection", render.covariance)),
        mock.patch.object(render, "project_gaussians", prof._wrap_timed("projection", render.project_gaussians)),
        mock.patch.object(render, "project_fused", prof._wrap_timed("projection", render.project_fused)),
        mock.patch.object(fused, "composite_forward", prof._wrap_timed("compositing", fused.composite_forward)),
        mock.patch.object(fused_autograd._Fused, "forward", staticmethod(prof._fused_forward(fused_forward))),
        mock.patch.object(fused_autograd._Fused, "backward", staticmethod(prof._fused_backward(fused_backward))),
        mock.patch.object(torch.optim.Adam, "step", prof._adam_step(adam_step)),
    ]
    with contextlib.ExitStack() as stack:
        for patch in patches:
            stack.enter_context(patch)
        yield prof
