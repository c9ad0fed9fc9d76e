"""A content-addressed artifact store on the local file system.

Files live at ``<root>/objects/<sha[:2]>/<sha>.<ext>``: identical content is
stored once, and a reference (``ArtifactRef``) names the bytes it expects.
Every write is atomic (temporary file in the target folder, fsync, rename) and
every read checks the SHA-256, so a missing or altered file raises an
``ArtifactError`` naming it instead of feeding wrong data to a stage. Arrays
are ``.npy`` (never pickle: ``allow_pickle=False`` on every load).
"""

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from numpy.typing import DTypeLike
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import ArtifactRef, MediaType
from pastel_core.errors import ArtifactError

_CHUNK = 1 << 22


class StoreSpec(BaseModel):
    """Where a store lives; passed between tasks instead of a handle."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    root: Path = Field(description="Store root folder; created on first write.")
    verify_on_read: bool = Field(True, description="Check each file's SHA-256 when it is read.")
    results_url: str | None = Field(
        None, pattern=r"^[a-z][a-z0-9+.-]*://\S+$",
        description="fsspec URL (s3://bucket/prefix, gs://..., file:///...) for Prefect's task results and cache "
                    "records, so that workers on other machines see the same cache; credentials come from the "
                    "environment (AWS_* for S3). None: under the store's root. The artifact files themselves "
                    "stay under `root`, which every worker must mount (a shared volume).")


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes, streamed."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


class ArtifactStore:
    """Read and write content-addressed files under ``spec.root``."""

    def __init__(self, spec: StoreSpec) -> None:
        self.spec = spec
        self.root = Path(spec.root)
        # Files verified by this process: (path, size, mtime_ns) -> sha256.
        self._verified: dict[tuple[str, int, int], str] = {}

    # -- paths -------------------------------------------------------------
    def path_of(self, ref: ArtifactRef) -> Path:
        """Absolute path of a referenced file (no check)."""
        return self.root / ref.path

    def _tmp_dir(self) -> Path:
        tmp = self.root / "tmp"
        tmp.mkdir(parents=True, exist_ok=True)
        return tmp

    def _commit(self, tmp_path: Path, sha: str, media_type: MediaType, **fields) -> ArtifactRef:
        rel = f"objects/{sha[:2]}/{sha}.{media_type.value}"
        final = self.root / rel
        final.parent.mkdir(parents=True, exist_ok=True)
        size = tmp_path.stat().st_size
        if final.exists() and final.stat().st_size == size:
            tmp_path.unlink()  # same content already stored
        else:
            os.replace(tmp_path, final)
            os.chmod(final, 0o444)  # stored objects are immutable
        return ArtifactRef(path=rel, sha256=sha, size_bytes=size, media_type=media_type, **fields)

    # -- writing -----------------------------------------------------------
    def put_bytes(self, data: bytes, media_type: MediaType, meaning: str = "") -> ArtifactRef:
        """Store raw bytes (an encoded PNG, a JSON document, ...)."""
        sha = hashlib.sha256(data).hexdigest()
        fd, tmp = tempfile.mkstemp(dir=self._tmp_dir(), suffix=f".{media_type.value}")
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        return self._commit(Path(tmp), sha, media_type, meaning=meaning)

    def put_array(self, array: np.ndarray, meaning: str = "") -> ArtifactRef:
        """Store one array as ``.npy``."""
        array = np.asarray(array)
        if array.dtype == object:
            raise ArtifactError("<memory>", "object arrays cannot be stored (pastel never pickles)")
        with self.array_writer(array.shape, array.dtype, meaning) as (out, result):
            out[...] = array
        return result[0]

    @contextlib.contextmanager
    def array_writer(
        self, shape: tuple[int, ...], dtype: DTypeLike, meaning: str = ""
    ) -> Iterator[tuple[np.ndarray, list[ArtifactRef]]]:
        """Fill a large array in place (a memory map), bounded memory.

        Yields ``(array, result)``; after the block ``result[0]`` is the ref.
        Nothing is stored if the block raises.
        """
        fd, tmp = tempfile.mkstemp(dir=self._tmp_dir(), suffix=".npy")
        os.close(fd)
        tmp_path = Path(tmp)
        result: list[ArtifactRef] = []
        try:
            out = np.lib.format.open_memmap(tmp_path, mode="w+", dtype=np.dtype(dtype), shape=tuple(shape))
            yield out, result
            out.flush()
            del out
            with open(tmp_path, "rb+") as handle:
                os.fsync(handle.fileno())
            sha = sha256_file(tmp_path)
            result.append(
                self._commit(tmp_path, sha, MediaType.NPY, shape=tuple(int(s) for s in shape),
                             dtype=np.dtype(dtype).name, meaning=meaning)
            )
        finally:
            tmp_path.unlink(missing_ok=True)

    def put_file(self, media_type: MediaType, write: Callable[[Path], None], meaning: str = "") -> ArtifactRef:
        """Store a file produced by ``write(path)`` (PNG, EXR or PLY writers)."""
        fd, tmp = tempfile.mkstemp(dir=self._tmp_dir(), suffix=f".{media_type.value}")
        os.close(fd)
        tmp_path = Path(tmp)
        try:
            write(tmp_path)
            with open(tmp_path, "rb+") as handle:
                os.fsync(handle.fileno())
            return self._commit(tmp_path, sha256_file(tmp_path), media_type, meaning=meaning)
        finally:
            tmp_path.unlink(missing_ok=True)

    def put_model(self, model: BaseModel, meaning: str = "") -> ArtifactRef:
        """Store a pydantic model as canonical JSON."""
        text = json.dumps(model.model_dump(mode="json"), indent=2, sort_keys=True)
        return self.put_bytes(text.encode("utf-8"), MediaType.JSON, meaning=meaning)

    # -- reading -----------------------------------------------------------
    def verify(self, ref: ArtifactRef) -> Path:
        """Check that a referenced file exists with the expected bytes.

        Raises:
            ArtifactError: naming the file, if it is missing or altered.
        """
        path = self.path_of(ref)
        try:
            stat = path.stat()
        except FileNotFoundError:
            raise ArtifactError(path, f"missing from the store (expected sha256 {ref.sha256[:12]}...)") from None
        if stat.st_size != ref.size_bytes:
            raise ArtifactError(path, f"size {stat.st_size} bytes but the reference expects {ref.size_bytes}")
        key = (str(path), stat.st_size, stat.st_mtime_ns)
        if self._verified.get(key) != ref.sha256:
            actual = sha256_file(path)
            if actual != ref.sha256:
                raise ArtifactError(path, f"content altered: sha256 {actual[:12]}... but expected {ref.sha256[:12]}...")
            self._verified[key] = actual
        return path

    def is_intact(self, ref: ArtifactRef) -> bool:
        """True if ``verify`` would pass."""
        try:
            self.verify(ref)
        except ArtifactError:
            return False
        return True

    def get_bytes(self, ref: ArtifactRef) -> bytes:
        path = self.verify(ref) if self.spec.verify_on_read else self.path_of(ref)
        return path.read_bytes()

    def get_array(self, ref: ArtifactRef, mmap: bool = False) -> np.ndarray:
        """Load a ``.npy`` array (memory-mapped read-only when ``mmap``)."""
        if ref.media_type is not MediaType.NPY:
            raise ArtifactError(self.path_of(ref), f"is {ref.media_type.value}, expected npy")
        path = self.verify(ref) if self.spec.verify_on_read else self.path_of(ref)
        try:
            array = np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise ArtifactError(path, f"not a readable .npy array: {exc}") from exc
        if ref.shape is not None and tuple(array.shape) != tuple(ref.shape):
            raise ArtifactError(path, f"array shape {array.shape} but the reference expects {ref.shape}")
        return array
