"""The checks of a self-calibrated focal length: field-of-view geometry, the verdict's rules, the subsets."""

import math

import numpy as np
import pytest

from pastel_core.estimate.focal import (
    FocalCheckConfig,
    focal_from_fov,
    fov_deg,
    judge_focal,
    no_fallback_error,
    pinhole_from_fov,
    subsets,
)

CFG = FocalCheckConfig()


def test_field_of_view_and_focal_length_invert_each_other():
    assert fov_deg(80.0, 160) == pytest.approx(90.0)  # f = w / 2 sees 90 degrees
    assert focal_from_fov(90.0, 160) == pytest.approx(80.0)
    assert fov_deg(152.0, 160) == pytest.approx(math.degrees(2 * math.atan(80 / 152)))
    for f in (20.0, 152.0, 5000.0):
        assert focal_from_fov(fov_deg(f, 640), 640) == pytest.approx(f)
    K = pinhole_from_fov(90.0, 160, 120, 3)
    assert K.shape == (3, 3, 3) and np.allclose(K[1], [[80, 0, 79.5], [0, 80, 59.5], [0, 0, 1]])


def test_the_verdict():
    good = judge_focal(152.0, 160, [150.5, 155.0], CFG)  # the demo's 48 frames: 2.1%
    assert good.confident and good.plausible and good.spread == pytest.approx(3.0 / 152.0)
    assert good.used == "self-calibrated" and "agree within 2.0%" in good.reason
    spread = judge_focal(184.5, 160, [176.3, 171.2], CFG)  # the demo's 16 frames: 7.2%
    assert not spread.confident and spread.plausible and "disagree by 7.2%" in spread.reason
    lost = judge_focal(152.0, 160, [150.0, None], CFG)
    assert not lost.confident and lost.spread is None and "could not both be reconstructed" in lost.reason
    assert not judge_focal(152.0, 160, [], CFG).confident  # a clip too short to split confirms nothing
    narrow = judge_focal(2000.0, 160, [], CFG)  # 4.6 degrees: a degenerate self-calibration
    assert not narrow.plausible and "outside the plausible 20 to 120 deg" in narrow.reason
    assert not judge_focal(20.0, 160, [20.0, 20.0], CFG).plausible  # 152 degrees
    error = str(no_fallback_error("clip", narrow))
    assert "clip" in error and "ingest.casual.fov_deg" in error and "2000.0 px" in error


def test_subsets_are_the_even_and_the_odd_frames():
    even, odd = subsets(17, CFG)
    assert even.tolist() == list(range(0, 17, 2)) and odd.tolist() == list(range(1, 17, 2))
    assert subsets(15, CFG) == []  # a subset of 7 frames is too short
