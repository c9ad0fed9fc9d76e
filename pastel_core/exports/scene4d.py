"""``scene4d.npz``: the whole dynamic scene for other tools, activated and
self-describing, so that NumPy alone moves it to any frame.

The stage checkpoints (``gaussians/checkpoint.py``) hold the parameters as
the optimiser sees them (logits, log-scales, 6D rotations); this export holds
what they mean (opacities, scales in scene units, RGB) plus the motion bases
and per-Gaussian weights. ``SCHEMA`` is its documentation (rendered into
``docs/artifacts.md``, with ``POSITIONS_SNIPPET``, which a test runs against
``GaussianScene.at_time``).
"""

import io

import numpy as np
import torch

from pastel_core.gaussians.model import GaussianScene

FORMAT = "pastel-scene4d"
VERSION = 1

#: name -> (dtype and shape, meaning). Ns static Gaussians, Nd dynamic, K motion bases, T frames.
SCHEMA: dict[str, tuple[str, str]] = {
    "format": ("str", f"`{FORMAT}`"),
    "version": ("int", f"{VERSION}"),
    "static_means": ("float32 [Ns, 3]", "Centres in world coordinates (OpenCV axes; metres when the scene is "
                                        "metric)."),
    "static_quats_wxyz": ("float32 [Ns, 4]", "Orientations, unit quaternions (w, x, y, z)."),
    "static_scales": ("float32 [Ns, 3]", "Standard deviations along the Gaussian's axes (scene units)."),
    "static_opacities": ("float32 [Ns]", "Opacity in [0, 1]."),
    "static_colors": ("float32 [Ns, 3]", "RGB in [0, 1] (no view dependence)."),
    "dynamic_means": ("float32 [Nd, 3]", "Centres in the canonical space, which the bases carry to each frame "
                                         "(the snippet below)."),
    "dynamic_quats_wxyz": ("float32 [Nd, 4]", "Orientations in the canonical space."),
    "dynamic_scales": ("float32 [Nd, 3]", "Standard deviations (scene units; motion is rigid, so they hold at "
                                          "every frame)."),
    "dynamic_opacities": ("float32 [Nd]", "Opacity in [0, 1]."),
    "dynamic_colors": ("float32 [Nd, 3]", "RGB in [0, 1]."),
    "motion_weights": ("float32 [Nd, K]", "Each dynamic Gaussian's weights over the motion bases (rows sum "
                                          "to 1)."),
    "basis_rot6d": ("float32 [K, T, 6]", "Each basis's rotation at each frame in the 6D representation: the "
                                         "first two rows of the rotation matrix (Zhou et al. 2019)."),
    "basis_translations": ("float32 [K, T, 3]", "Each basis's translation at each frame (scene units)."),
    "canonical_frame": ("int", "The frame whose points initialised the dynamic Gaussians; the bases start as "
                               "the identity there (the fit moves them, so apply them at this frame too)."),
    "frame_times": ("int64 [T]", "The time index t of each frame (the training split's `time_ids`)."),
}

#: What a user needs to place the Gaussians at frame ``t``: the blend is of the 6D rotations, then
#: Gram-Schmidt (a blend of rotation matrices would not be one).
POSITIONS_SNIPPET = '''\
import numpy as np


def positions_at(path, t):
    """World positions of every Gaussian at frame t (0 <= t < T): static first, then dynamic."""
    scene = np.load(path)
    w = scene["motion_weights"]                                 # [Nd, K]
    r6 = w @ scene["basis_rot6d"][:, t]                         # [Nd, 6]: the blended 6D rotation
    b1 = r6[:, :3] / np.linalg.norm(r6[:, :3], axis=1, keepdims=True)
    a2 = r6[:, 3:] - (b1 * r6[:, 3:]).sum(1, keepdims=True) * b1
    b2 = a2 / np.linalg.norm(a2, axis=1, keepdims=True)
    rotation = np.stack([b1, b2, np.cross(b1, b2)], axis=1)     # [Nd, 3, 3]: rows b1, b2, b1 x b2
    translation = w @ scene["basis_translations"][:, t]         # [Nd, 3]
    moving = np.einsum("nij,nj->ni", rotation, scene["dynamic_means"]) + translation
    return np.concatenate([scene["static_means"], moving])
'''


def _unit(quats: torch.Tensor) -> np.ndarray:
    return torch.nn.functional.normalize(quats.detach().float(), dim=-1).cpu().numpy()


def scene4d_arrays(model: GaussianScene, frame_times: tuple[int, ...]) -> dict[str, np.ndarray]:
    """The export's arrays (``SCHEMA``'s names) of ``model``, whose frames are at ``frame_times``."""
    if len(frame_times) != model.num_frames:
        raise ValueError(f"{len(frame_times)} frame times for a scene of {model.num_frames} frames")
    out: dict[str, np.ndarray] = {"format": np.array(FORMAT), "version": np.array(VERSION)}
    with torch.no_grad():
        for which in ("static", "dynamic"):
            gset = getattr(model, which)
            out[f"{which}_means"] = gset.means.detach().float().cpu().numpy()
            out[f"{which}_quats_wxyz"] = _unit(gset.quats)
            out[f"{which}_scales"] = torch.exp(gset.log_scales).float().cpu().numpy()
            out[f"{which}_opacities"] = torch.sigmoid(gset.opacity_logits).float().cpu().numpy()
            out[f"{which}_colors"] = torch.sigmoid(gset.color_logits).float().cpu().numpy()
        out["motion_weights"] = torch.softmax(model.motion_logits, -1).float().cpu().numpy()
        out["basis_rot6d"] = model.bases.rot6d.detach().float().cpu().numpy()
        out["basis_translations"] = model.bases.transl.detach().float().cpu().numpy()
    out["canonical_frame"] = np.array(model.bases.canonical_t)
    out["frame_times"] = np.asarray(frame_times, np.int64)
    if set(out) != set(SCHEMA):
        raise AssertionError(f"scene4d arrays {sorted(out)} differ from the documented {sorted(SCHEMA)}")
    return out


def encode_scene4d(model: GaussianScene, frame_times: tuple[int, ...]) -> bytes:
    """``scene4d.npz``'s bytes (uncompressed NPZ, no pickled objects)."""
    buffer = io.BytesIO()
    np.savez(buffer, **scene4d_arrays(model, frame_times))
    return buffer.getvalue()
