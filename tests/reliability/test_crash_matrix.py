"""A sample of the crash matrix (``pastel bench reliability`` runs all of it): ``pastel run`` killed with
SIGKILL inside a stage; nothing partial is visible, and the re-run reuses exactly the finished stages and
gives the outputs of an uninterrupted run, byte for byte."""

import pytest

from bench.reliability import crash_matrix
from tests.helpers.cli import child_env

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1800)]

#: One trial each: the panorama (Numba kernels, loaded from the session's cache) and the fit (a long
#: optimisation, after which most stages are finished); about 3 minutes on 2 cores. ``pastel bench reliability``
#: kills every stage.
SAMPLE = ("panorama", "fit")


def test_sigkill_inside_stages_then_resume_equals_uninterrupted(tiny_scene, tmp_path):
    """Without the matrix's warm-up run: the kernels load from the session's Numba cache, and every trial's
    outputs are compared with the uninterrupted reference run's."""
    summary = crash_matrix(tiny_scene, tmp_path, stages=SAMPLE, trials=1, seed=1, child_environment=child_env,
                           warm_up=False)
    for result in summary["results"]:
        assert result["killed_by_signal"] and result["killed_in"] == result["stage"], result  # aimed, landed
        assert not result["partial_files"], result
        assert result["resumed"], result
        assert result["reused_exactly_the_finished"], result  # no completed stage recomputed, none skipped
        assert result["identical"], result
    assert summary["survived"] == summary["landed"] == summary["trials"] == len(SAMPLE)
