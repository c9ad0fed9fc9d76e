"""Typed errors survive pickling: a scene failing in a process-pool worker reaches the parent intact."""

import pickle

import pytest

from pastel_core.errors import ArtifactError, ConfigError, SceneError, ShapeError


@pytest.mark.parametrize("error", [
    SceneError("/data/scene/camera/0_00000.json", "missing 'focal_length'"),
    ArtifactError("/store/ab/manifest.json", "sha256 differs"),
    ShapeError("depth_m", (3, 4), "(H, W)"),
    ConfigError("fit.steps: expected an integer"),
])
def test_round_trip_keeps_type_message_and_fields(error):
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is type(error)
    assert str(copy) == str(error)
    assert copy.__dict__ == error.__dict__


def test_a_stage_error_from_inside_names_its_scene_once():
    from pastel_core.errors import StageError, naming_scene

    with pytest.raises(StageError, match=r"^scene windmill: no static pixel$"):
        with naming_scene("windmill"):
            raise StageError("no static pixel")
    with pytest.raises(StageError, match=r"^scene windmill: said already$"):
        with naming_scene("windmill"):
            raise StageError("scene windmill: said already")
    with pytest.raises(KeyError):  # not a stage error: as it is
        with naming_scene("windmill"):
            raise KeyError("x")
