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
    import s3fs

    s3fs.S3FileSystem.clear_instance_cache()  # an instance of an earlier test would call that test's server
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


def test_a_report_on_remote_storage_opens_from_anywhere_by_its_link(s3, tmp_path):
    """The page and its files are uploaded; the link and the page's references are signed URLs that a plain
    HTTP client, without credentials, opens."""
    import urllib.request

    from flows.remote_report import local_references, publish_report

    page = tmp_path / "run" / "report.html"
    (page.parent / "report_files").mkdir(parents=True)
    (page.parent / "report_files" / "thumb.png").write_bytes(b"\x89PNG fake")
    (page.parent / "report_files" / "trajectory 0.mp4").write_bytes(b"fake mp4")
    page.write_text('<a href="#metrics">m</a><img src="report_files/thumb.png">'
                    '<video src="report_files/trajectory%200.mp4"></video><a href="https://example.org/x">x</a>'
                    '<img src="report_files/missing.png">')
    assert local_references(page.read_text(), page.parent) == ["report_files/thumb.png",
                                                              "report_files/trajectory%200.mp4"]
    link = publish_report(page, "s3://pastel/job-1", "report-windmill")
    keys = {o["Key"] for o in s3.list_objects_v2(Bucket="pastel", Prefix="job-1/reports/")["Contents"]}
    assert keys == {"job-1/reports/report-windmill/report.html", "job-1/reports/report-windmill/report_files/thumb.png",
                    "job-1/reports/report-windmill/report_files/trajectory 0.mp4"}
    assert link.startswith("http://127.0.0.1:") and "Signature" in link
    html = urllib.request.urlopen(link).read().decode()  # noqa: S310  (the local moto server)
    assert 'href="#metrics"' in html and 'href="https://example.org/x"' in html
    assert 'src="report_files/missing.png"' in html  # not a file of the page: left as it was
    media = [m for m in html.split('"') if m.startswith("http://127.0.0.1:")]
    assert len(media) == 2
    assert {urllib.request.urlopen(m).read() for m in media} == {b"\x89PNG fake", b"fake mp4"}  # noqa: S310


def test_the_report_link_artifact_is_the_remote_page(s3, tmp_path, prefect_harness):
    from prefect import flow, get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    from flows.runner import publish_page

    page = tmp_path / "report.html"
    page.write_text("<p>a run</p>")

    @flow
    def run() -> None:
        publish_page(lambda: page, "run report of windmill", "report-windmill-remote", "s3://pastel/job-2")

    run()
    with get_client(sync_client=True) as client:
        (artifact,) = client.read_artifacts(artifact_filter=ArtifactFilter(
            key=ArtifactFilterKey(any_=["report-windmill-remote"])))
    assert artifact.type == "markdown" and "http://127.0.0.1:" in artifact.data and "file://" not in artifact.data
