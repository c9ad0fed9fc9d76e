"""Dotted overrides, config files and presets on ReconstructParams."""

import pytest

from pastel_core.errors import ConfigError
from pastel_core.jobs.presets import PRESETS, preset_params
from pastel_core.params import (
    ReconstructParams,
    describe_fields,
    load_params,
    parse_assignment,
    read_config_file,
    with_overrides,
)


def test_parse_assignment_reads_json_else_string():
    assert parse_assignment("refine.unreliable_ssim=0.1") == ("refine.unreliable_ssim", 0.1)
    assert parse_assignment("trajectory.align=false") == ("trajectory.align", False)
    assert parse_assignment("prior.backend=inpaint") == ("prior.backend", "inpaint")
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_assignment("refine.steps")


def test_overrides_validate_and_name_the_key():
    p = with_overrides(ReconstructParams(), {"refine.unreliable_ssim": 0.5, "trajectory.num_directions": 2})
    assert p.refine.unreliable_ssim == 0.5 and p.trajectory.num_directions == 2
    assert p.fit == ReconstructParams().fit  # untouched
    with pytest.raises(ConfigError, match="unknown key 'refine.nope'.*known: .*unreliable_ssim"):
        with_overrides(p, {"refine.nope": 1})
    with pytest.raises(ConfigError, match="unknown key 'nope.x'"):
        with_overrides(p, {"nope.x": 1})
    with pytest.raises(ConfigError, match=r"refine.unreliable_ssim: .*less than or equal to 1 \(got 3\)"):
        with_overrides(p, {"refine.unreliable_ssim": 3})


@pytest.mark.parametrize("suffix, text", [
    (".json", '{"refine": {"steps": 7}, "trajectory": {"align": false}}'),
    (".toml", "[refine]\nsteps = 7\n[trajectory]\nalign = false\n"),
    (".yaml", "refine:\n  steps: 7\ntrajectory:\n  align: false\n"),
])
def test_config_files_then_set_wins(tmp_path, suffix, text):
    path = tmp_path / f"cfg{suffix}"
    path.write_text(text)
    assert read_config_file(path) == {"refine.steps": 7, "trajectory.align": False}
    p = load_params(path, ("refine.steps=9",))
    assert p.refine.steps == 9 and p.trajectory.align is False


def test_bad_config_file_names_the_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="bad.json: not valid json"):
        read_config_file(path)
    with pytest.raises(ConfigError, match="missing.toml: cannot read"):
        read_config_file(tmp_path / "missing.toml")


def test_presets_apply_and_unknown_is_an_error():
    for name in PRESETS:
        preset_params(name)
    assert preset_params("smoke").fit.steps < ReconstructParams().fit.steps
    with pytest.raises(ConfigError, match="unknown preset 'fast'"):
        preset_params("fast")


def test_every_leaf_field_is_described():
    rows = describe_fields()
    keys = [k for k, _, _ in rows]
    assert "refine.unreliable_ssim" in keys and "ingest.pose_noise_deg" in keys
    assert all(desc for _, _, desc in rows), [k for k, _, d in rows if not d]


def test_alpha_read_as_two_pi_over_m_follows_m_and_small_m_is_refused_before_any_work():
    params = with_overrides(ReconstructParams(), {"panorama.alpha_deg": None})
    assert params.panorama.for_directions(8).alpha_deg == 45.0
    assert with_overrides(params, {"trajectory.num_directions": 3}).panorama.for_directions(3).alpha_deg == 120.0
    assert ReconstructParams().panorama.for_directions(2).alpha_deg == 60.0  # a number stays a number
    with pytest.raises(ConfigError, match="num_directions=2 gives 180 degrees: expected M >= 3") as err:
        with_overrides(params, {"trajectory.num_directions": 2})
    assert "got {" not in str(err.value)  # the message names the keys, not the whole config
