"""``pastel bench gaussians``' summary on hand-made rows (the pipeline runs per variant are what the bench itself
does; here only the arithmetic and the table)."""

import pytest

from bench.gaussians import HEADLINE, headline, markdown, summarise


def _diagnosis(train, val, count, faint):
    stats = {"count": count, "large_faint_fraction": faint}
    return {"fit": {"train": {"psnr": train}, "val": {"psnr": val, "psnr_dynamic": val - 5, "psnr_static": val + 1},
                    "gaussians": {"static": stats, "dynamic": {"count": 10, "large_faint_fraction": 0.0}}}}


def test_headline_takes_the_fit_diagnosis_beside_the_scores():
    out = headline({"val_mpsnr": 26.0, "val_mpsnr_fit": 25.5}, _diagnosis(33.0, 20.0, 1000, 0.01))
    assert out["fit_train_psnr"] == 33.0 and out["fit_val_psnr"] == 20.0 and out["fit_val_dynamic"] == 15.0
    assert out["fit_gaussians"] == 1010 and out["fit_large_faint"] == 0.01 and out["val_mpsnr"] == 26.0
    # a scene without val views (a video) is diagnosed on its held-out frames
    held = _diagnosis(30.0, 24.0, 5, 0.0)
    held["fit"]["holdout"] = held["fit"].pop("val")
    assert headline({}, held)["fit_val_psnr"] == 24.0


def test_means_and_paired_differences_leave_failed_rows_out():
    rows = {"a": {"default": {"val_mpsnr": 26.0, "refine_gain": 0.5}, "new": {"val_mpsnr": 27.0, "refine_gain": -0.2}},
            "b": {"default": {"val_mpsnr": 24.0, "refine_gain": 0.1}, "new": {"val_mpsnr": 26.0, "refine_gain": 0.3}},
            "c": {"default": {"val_mpsnr": 20.0}}}  # the new variant failed on c
    out = summarise(rows, "default")
    assert list(out) == ["default", "new"] and set(out["new"]) == set(HEADLINE)
    new = out["new"]["val_mpsnr"]
    assert new["value"] == {"n": 2, "mean": 26.5, "min": 26.0, "max": 27.0}
    assert new["minus_default"]["mean"] == pytest.approx(1.5) and new["minus_default"]["n"] == 2
    assert out["default"]["val_mpsnr"]["value"]["mean"] == pytest.approx(70 / 3)
    # the worst scene's refinement gain is the min: what "never below the fit" is read on
    assert out["new"]["refine_gain"]["value"]["min"] == pytest.approx(-0.2)
    table = markdown(out, "default")
    assert "| new | 26.5 (+1.5) |" in table and "| default | 23.3 |" in table
    assert table.count("\n") == 4 and "n/a" in table  # no Gaussians were diagnosed
