"""``store.results_url``: Prefect's results and cache records on an S3 location (a local moto server, loopback
only) instead of under the store's root; a second flow run is a cache hit read from the bucket."""

import socket

import pytest

from pastel_core.fileio.store import StoreSpec
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig


@pytest.fixture
def s3(monkeypatch):
    moto_server = pytest.importorskip("moto.server", reason="moto[server] is not installed (dev extra)")
    pytest.importorskip("s3fs", reason="s3fs is not installed (dev extra)")
    import boto3

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    endpoint = f"http://127.0.0.1:{port}"
    for key, value in {"AWS_ACCESS_KEY_ID": "test", "AWS_SECRET_ACCESS_KEY": "test",
                       "AWS_DEFAULT_REGION": "us-east-1", "AWS_ENDPOINT_URL": endpoint}.items():
        monkeypatch.setenv(key, value)
    client = boto3.client("s3", endpoint_url=endpoint)
    client.create_bucket(Bucket="pastel")
    try:
        yield client
    finally:
        server.stop()


def test_results_and_cache_records_live_in_the_bucket(s3, tiny_scene, tmp_path, prefect_harness):
    from prefect import flow

    from tasks.caching import bind_to_store
    from tasks.ingest import ingest

    store = StoreSpec(root=tmp_path / "store", results_url="s3://pastel/job-1")
    source = describe_scene(tiny_scene)

    @flow
    def once() -> str:
        return bind_to_store(ingest, "ingest", store)(source, IngestConfig(), store, return_state=True).name

    assert once() == "Completed"
    keys = [o["Key"] for o in s3.list_objects_v2(Bucket="pastel", Prefix="job-1/prefect/")["Contents"]]
    assert any(k.startswith("job-1/prefect/results/") for k in keys)
    assert any(k.startswith("job-1/prefect/cache-keys/") for k in keys)
    assert not (tmp_path / "store" / "prefect").exists()  # nothing of Prefect's under the local root
    assert once() == "Cached"  # a new flow run finds the record in the bucket
    with pytest.raises(ValueError, match="results_url"):
        StoreSpec(root=tmp_path, results_url="no scheme")
