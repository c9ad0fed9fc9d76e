"""Every case of the broken-input corpus gets its typed error naming the file and the problem, and leaves
what the store already held intact."""

import shutil

import pytest

from pastel_core.estimate.stage import EstimateConfig, estimate_stage
from pastel_core.evaluate.holdout import HoldoutConfig
from pastel_core.expand.stage import ExpandConfig, expand_stage
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.panorama.stage import PanoramaConfig, panorama_stage
from pastel_core.scenes.source import describe_scene, printable_path
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.synth import export
from pastel_core.trajectory.stage import TrajectoryConfig, trajectory_stage
from tests.reliability.corpus import CASES


@pytest.fixture(scope="module")
def bases(tiny_scene, tmp_path_factory):
    root = tmp_path_factory.mktemp("bases")
    return {"dycheck": tiny_scene, "kubric": export.export_kubric(tiny_scene, root / "scn00001"),
            "nsff": export.export_nsff(tiny_scene, root / "nsff")}


@pytest.fixture(scope="module")
def filled_store(tiny_scene, tmp_path_factory):
    """A store that already holds a good scene: no failure may damage it."""
    store = ArtifactStore(StoreSpec(root=tmp_path_factory.mktemp("filled") / "store"))
    scene = ingest_stage(describe_scene(tiny_scene), IngestConfig(), store)
    return store, scene.refs()


def test_the_corpus_is_large_and_its_names_unique():
    assert len(CASES) >= 30 and len({c.name for c in CASES}) == len(CASES)


def run_through(last: str, scene_path, store) -> None:
    """The stages from ingest to ``last``, at small sizes."""
    scene = ingest_stage(describe_scene(scene_path), IngestConfig(require_depth=True), store)
    if last == "ingest":
        return
    scene = estimate_stage(scene, EstimateConfig(), HoldoutConfig(), store)
    if last == "estimate":
        return
    panorama = panorama_stage(scene, PanoramaConfig(width_px=256, height_px=128).for_directions(8), store)
    plan = trajectory_stage(scene, panorama, TrajectoryConfig(compare_baselines=False), store)
    assert last == "expand", last
    expand_stage(scene, plan, ExpandConfig(), store)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_broken_input_is_a_typed_error_naming_the_file(case, bases, filled_store, tmp_path):
    work = tmp_path / "case"
    if case.base == "none":
        work.mkdir()
    else:
        work = work / bases[case.base].name  # Kubric-4D names its files after the folder
        shutil.copytree(bases[case.base], work, symlinks=True)
    scene_path = case.breaker(work)
    store, refs = filled_store
    with pytest.raises(case.error, match=case.match) as info:
        run_through(case.through, scene_path, store)
        pytest.fail(f"{case.name}: the stages through {case.through} accepted the broken input")
    error = info.value
    if hasattr(error, "path"):
        assert printable_path(error.path).endswith(case.path_suffix), (error.path, case.path_suffix)
    message = str(error)
    assert "\n" not in message.strip() and len(message) < 600
    message.encode("utf-8")  # printable in a report or a terminal
    assert all(store.is_intact(ref) for ref in refs)  # nothing already stored is damaged
    leftovers = list((store.root / "tmp").glob("*")) if (store.root / "tmp").exists() else []
    assert not leftovers, leftovers
