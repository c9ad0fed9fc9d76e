"""The ablation variants and the orderings check."""

import pytest

from pastel_core.artifacts.jobs import AblationRow, SceneStatus
from pastel_core.errors import ConfigError
from pastel_core.jobs.ablation import (
    GROUPS,
    OWN_GROUPS,
    VARIANTS,
    ablation_markdown,
    orderings,
    paper_row,
    select_variants,
)
from pastel_core.jobs.paper import ABLATION, SUSPECT
from pastel_core.params import ReconstructParams, with_overrides


def test_every_variant_is_valid_and_has_its_paper_row():
    for v in VARIANTS:
        with_overrides(ReconstructParams(), v.overrides)
        assert bool(paper_row(v)) == (v.group not in OWN_GROUPS), (v.group, v.name)
    assert GROUPS == ("components", "M", "L", "epsilon", "depth noise", "pose noise", "readings", "4d", "steps")
    # one default row per table, and it changes nothing
    for group in GROUPS:
        defaults = [v for v in VARIANTS if v.group == group and v.default]
        assert len(defaults) == 1 and defaults[0].overrides == {}
    with pytest.raises(ConfigError, match="unknown ablation group"):
        select_variants(("nope",))


def _row(group, variant, psnr, beyond, paper_psnr, overrides=None):
    return AblationRow(group=group, variant=variant, overrides=overrides or {}, status=SceneStatus.COMPLETED,
                       run_dir="x", metrics={"psnr": psnr, "beyond_psnr": beyond}, paper={"psnr": paper_psnr},
                       reran=("refine",))


def test_orderings_say_which_claims_hold():
    rows = [_row("epsilon", "0.3", 20.0, 18.0, 18.54), _row("epsilon", "0.1", 19.0, 18.5, 18.29, {"x": 0.1})]
    (claim,) = orderings(rows)
    assert claim.startswith("[epsilon] 0.3 > 0.1 (paper PSNR 18.54 > 18.29)")
    assert "psnr 20.00 vs 19.00: reproduced" in claim
    assert "beyond_psnr 18.00 vs 18.50: NOT reproduced" in claim
    text = ablation_markdown("tiny", rows)
    assert "## epsilon" in text and "18.54" in text and "| 0.1 | 19.00" in text and "(?)" not in text


def test_a_suspect_paper_row_is_flagged_and_left_out_of_the_orderings():
    # the reason given is true of the published rows
    assert ABLATION["depth noise", "1%"] == ABLATION["epsilon", "0.1"] != ABLATION["depth noise", "0%"]
    assert set(SUSPECT) == {("depth noise", "1%")}
    rows = [_row("depth noise", "0%", 20.0, 18.0, 18.54), _row("depth noise", "1%", 21.0, 18.5, 18.29, {"x": 1}),
            _row("depth noise", "5%", 19.0, 17.0, 17.40, {"x": 5})]
    claims = orderings(rows)
    assert claims[0].startswith("[depth noise] 0% > 1%: not checked: the paper's row repeats its epsilon = 0.1")
    assert claims[1].startswith("[depth noise] 0% > 5% (paper PSNR 18.54 > 17.40)") and len(claims) == 2
    text = ablation_markdown("tiny", rows)
    assert "18.29 (?)" in text and "17.40 (?)" not in text
    assert "(?) 1%: the paper's row repeats its epsilon = 0.1 row exactly" in text
