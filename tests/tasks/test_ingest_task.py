"""The ingest task's body and its cache key, without a Prefect server."""

from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig
from tasks.caching import StageCodeVersion, stage_cache_policy
from tasks.ingest import ingest


def test_task_body_returns_a_manifest_whose_files_are_intact(tiny_scene, tmp_path):
    store = StoreSpec(root=tmp_path / "store")
    manifest = ingest.fn(describe_scene(tiny_scene), IngestConfig(), store)
    assert manifest.stats.num_train == len(manifest.splits["train"].item_ids)
    assert all(ArtifactStore(store).is_intact(ref) for ref in manifest.refs())


def test_cache_key_ignores_the_store_location_but_not_the_config(tiny_scene, tmp_path):
    policy = stage_cache_policy("ingest")
    source = describe_scene(tiny_scene)

    def key(cfg, root):
        return policy.compute_key(None, {"source": source, "cfg": cfg, "store": StoreSpec(root=root)}, {})

    assert key(IngestConfig(), tmp_path / "a") == key(IngestConfig(), tmp_path / "b")
    assert key(IngestConfig(), tmp_path / "a") != key(IngestConfig(factor=1), tmp_path / "a")
    other_source = source.model_copy(update={"fingerprint": "0" * 64})
    other_key = policy.compute_key(None, {"source": other_source, "cfg": IngestConfig()}, {})
    assert other_key != key(IngestConfig(), tmp_path)
    assert any(isinstance(p, StageCodeVersion) for p in policy.policies)
