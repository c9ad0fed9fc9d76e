import os

import numpy as np
import pytest
from pydantic import BaseModel

from pastel_core.artifacts.models import MediaType
from pastel_core.errors import ArtifactError
from pastel_core.fileio.images import read_exr, read_png, write_exr, write_png
from pastel_core.fileio.ply import read_ply, write_ply
from pastel_core.fileio.store import ArtifactStore, StoreSpec, sha256_file


@pytest.fixture
def store(tmp_path) -> ArtifactStore:
    return ArtifactStore(StoreSpec(root=tmp_path / "store"))


def test_array_round_trip_is_content_addressed(store):
    array = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    ref = store.put_array(array, "test")
    assert ref.path == f"objects/{ref.sha256[:2]}/{ref.sha256}.npy"
    assert sha256_file(store.path_of(ref)) == ref.sha256
    assert ref.shape == (2, 3, 4) and ref.dtype == "float32"
    np.testing.assert_array_equal(store.get_array(ref), array)
    np.testing.assert_array_equal(store.get_array(ref, mmap=True), array)
    assert store.put_array(array.copy(), "again") .sha256 == ref.sha256  # stored once


def test_altered_file_raises_naming_it(store):
    ref = store.put_array(np.zeros(100, np.uint8))
    path = store.path_of(ref)
    os.chmod(path, 0o644)
    data = bytearray(path.read_bytes())
    data[-1] = 7
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="content altered") as info:
        store.get_array(ref)
    assert info.value.path == path
    assert not store.is_intact(ref)


def test_missing_and_truncated_files_raise(store):
    ref = store.put_array(np.ones(10))
    path = store.path_of(ref)
    os.chmod(path, 0o644)
    path.write_bytes(path.read_bytes()[:20])
    with pytest.raises(ArtifactError, match="size"):
        store.verify(ref)
    path.unlink()
    with pytest.raises(ArtifactError, match="missing") as info:
        store.get_array(ref)
    assert str(path) in str(info.value)


def test_failed_writer_stores_nothing(store):
    with pytest.raises(RuntimeError):
        with store.array_writer((4, 4), np.float32) as (out, _):
            out[:] = 1
            raise RuntimeError("crash mid-stage")
    assert not list((store.root / "tmp").iterdir())
    assert not (store.root / "objects").exists()


def test_objects_are_read_only_and_never_pickled(store):
    ref = store.put_array(np.zeros(3))
    assert not os.stat(store.path_of(ref)).st_mode & 0o222
    with pytest.raises(ArtifactError, match="pickle"):
        store.put_array(np.array([{"a": 1}], dtype=object))


def test_model_json(store):
    class M(BaseModel):
        a: int
        b: str

    ref = store.put_model(M(a=1, b="x"))
    assert ref.media_type is MediaType.JSON
    assert b'"a": 1' in store.get_bytes(ref)


def test_png_exr_ply_through_the_store(store, tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (6, 5, 3), dtype=np.uint8)
    ref = store.put_file(MediaType.PNG, lambda p: write_png(p, rgb))
    np.testing.assert_array_equal(read_png(store.verify(ref)), rgb)

    depth = rng.random((6, 5)).astype(np.float32)  # 2-D on purpose: the OIIO bug
    ref = store.put_file(MediaType.EXR, lambda p: write_exr(p, depth, ("Z",)))
    np.testing.assert_array_equal(read_exr(store.verify(ref), ("Z",))[..., 0], depth)

    multi = rng.random((4, 3, 3)).astype(np.float32)
    write_exr(tmp_path / "m.exr", multi, ("Z", "N.X", "mask"))
    np.testing.assert_array_equal(read_exr(tmp_path / "m.exr", ("mask", "Z"))[..., 0], multi[..., 2])

    points, colors = rng.random((50, 3)), rng.random((50, 3))
    ref = store.put_file(MediaType.PLY, lambda p: write_ply(p, points, colors))
    got_points, got_colors = read_ply(store.verify(ref))
    np.testing.assert_allclose(got_points, points)
    np.testing.assert_allclose(got_colors, colors, atol=0.5 / 255 + 1e-9)  # PLY stores uint8 colours


def test_png_read_errors(tmp_path):
    with pytest.raises(ArtifactError, match="missing"):
        read_png(tmp_path / "none.png")
    bad = tmp_path / "bad.png"
    write_png(bad, np.zeros((8, 8, 3), np.uint8))
    bad.write_bytes(bad.read_bytes()[:30])
    with pytest.raises(ArtifactError, match="decodable"):
        read_png(bad)


def test_atomic_writes_get_the_usual_permissions(tmp_path):
    from pastel_core.fileio.atomic import FILE_MODE, atomic_write_text

    atomic_write_text(tmp_path / "report.json", "{}")
    assert (tmp_path / "report.json").stat().st_mode & 0o777 == FILE_MODE
