"""The 4D Gaussian scene as a store artifact: every parameter in one NPZ (no pickle)."""

import io

import numpy as np

from pastel_core.artifacts.models import ArtifactRef, MediaType
from pastel_core.errors import ArtifactError
from pastel_core.fileio.store import ArtifactStore
from pastel_core.gaussians.model import GaussianScene


def save_checkpoint(scene: GaussianScene, store: ArtifactStore, meaning: str) -> ArtifactRef:
    buffer = io.BytesIO()
    np.savez(buffer, **scene.arrays())
    return store.put_bytes(buffer.getvalue(), MediaType.NPZ, meaning)


def load_checkpoint(ref: ArtifactRef, store: ArtifactStore) -> GaussianScene:
    try:
        with np.load(store.verify(ref), allow_pickle=False) as data:
            return GaussianScene.from_arrays({k: data[k] for k in data.files})
    except (KeyError, ValueError) as err:
        raise ArtifactError(store.path_of(ref), f"not a GaussianScene checkpoint: {err}") from err
