"""Optical flow between two frames, ``flow[y, x] = (dx, dy)`` from frame a to frame b (pixels).

Backends (``EstimateConfig.flow``):

* ``dis``: OpenCV's DIS, medium preset, on grey images. Offline, ~12 ms per
  256x192 pair on two cores, end-point error 0.20 px on a textured synthetic
  scene: the default.
* ``raft``: torchvision's RAFT-large from a local checkpoint
  (``raft_large_C_T_SKHT_V2-ff5fadd5.pth``); needs torchvision (the ``gpu``
  extra) and never downloads.
"""

from pathlib import Path

import cv2
import numpy as np

from pastel_core.errors import BackendError

RAFT_CHECKPOINT = "raft_large_C_T_SKHT_V2-ff5fadd5.pth"


def _grey(rgb_u8: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb_u8), cv2.COLOR_RGB2GRAY)


class DisFlow:
    """Dense inverse search (Kroeger et al. 2016) through OpenCV.

    DIS matches 8 px patches, too coarse for small frames: a pair whose longer
    side is under ``min_side_px`` is upsampled (bicubic) by the integer factor
    that reaches it, and the flow is area-averaged back and divided by it. On
    the ``demo`` scene at 160x120 this lifts the dynamic-mask IoU from 0.79 to
    0.89 (x3 to 480 px).
    """

    name = "dis"

    def __init__(self, min_side_px: int = 480) -> None:
        self._dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
        self.min_side_px = min_side_px

    def __call__(self, rgb_a: np.ndarray, rgb_b: np.ndarray) -> np.ndarray:
        height, width = rgb_a.shape[:2]
        scale = max(1, -(-self.min_side_px // max(height, width)))
        grey_a, grey_b = _grey(rgb_a), _grey(rgb_b)
        if scale == 1:
            return self._dis.calc(grey_a, grey_b, None).astype(np.float32)
        size = (width * scale, height * scale)
        big = [cv2.resize(g, size, interpolation=cv2.INTER_CUBIC) for g in (grey_a, grey_b)]
        flow = self._dis.calc(big[0], big[1], None)
        return (cv2.resize(flow, (width, height), interpolation=cv2.INTER_AREA) / scale).astype(np.float32)


class RaftFlow:
    """RAFT-large (torchvision) from ``weights_dir / RAFT_CHECKPOINT``; inputs padded to multiples of 8."""

    name = "raft"

    def __init__(self, weights_dir: Path | None, device: str = "cpu", iterations: int = 20) -> None:
        if weights_dir is None or not (Path(weights_dir) / RAFT_CHECKPOINT).is_file():
            raise BackendError(f"flow backend 'raft' needs {RAFT_CHECKPOINT} in estimate.weights_dir "
                               f"(got {weights_dir}); pastel never downloads weights")
        try:
            import torch
            from torchvision.models.optical_flow import raft_large
        except ImportError as exc:
            raise BackendError(f"flow backend 'raft' needs torchvision (pip install 'pastel[gpu]'): {exc}") from None
        self._torch = torch
        self._model = raft_large(weights=None)
        self._model.load_state_dict(torch.load(Path(weights_dir) / RAFT_CHECKPOINT, map_location="cpu",
                                                weights_only=True))
        self._model.eval().to(device)
        self._device, self._iterations = device, iterations

    def __call__(self, rgb_a: np.ndarray, rgb_b: np.ndarray) -> np.ndarray:
        torch = self._torch
        height, width = rgb_a.shape[:2]
        pad_h, pad_w = -height % 8, -width % 8

        def prep(rgb):
            x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float() / 127.5 - 1.0
            return torch.nn.functional.pad(x, (0, pad_w, 0, pad_h), mode="replicate").to(self._device)

        with torch.inference_mode():
            flow = self._model(prep(rgb_a), prep(rgb_b), num_flow_updates=self._iterations)[-1]
        return flow[0, :, :height, :width].permute(1, 2, 0).cpu().numpy().astype(np.float32)


class FlowPairs:
    """The flows between frames of one clip, each pair computed once and kept until ``release_below``."""

    def __init__(self, rgb: np.ndarray, flow_fn) -> None:
        self._rgb, self._flow_fn = rgb, flow_fn
        self._flows: dict[tuple[int, int], np.ndarray] = {}

    def __call__(self, a: int, b: int) -> np.ndarray:
        """``[H, W, 2]`` float32 flow from frame a to frame b."""
        if (a, b) not in self._flows:
            self._flows[(a, b)] = self._flow_fn(self._rgb[a], self._rgb[b])
        return self._flows[(a, b)]

    def release_below(self, frame: int) -> None:
        """Forget the pairs whose frames all lie before ``frame``."""
        for key in [k for k in self._flows if max(k) < frame]:
            del self._flows[key]


def make_flow(name: str, weights_dir: Path | None = None, device: str = "cpu"):
    if name == "dis":
        return DisFlow()
    if name == "raft":
        return RaftFlow(weights_dir, device)
    raise BackendError(f"unknown flow backend {name!r}; expected 'dis' or 'raft'")
