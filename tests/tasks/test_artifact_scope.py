"""Artifact keys inside a scope (an ablation variant's run) end with it, so runs of one scene keep their
own artifacts; the scope reaches the task bodies of the flow that set it, and ends with it."""

from tasks.publish import artifact_key, artifact_scope


def test_a_scope_reaches_task_bodies_and_their_artifacts(prefect_harness):
    from prefect import flow, get_client, task
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    from tasks.progress import StageProgress

    @task
    def fit_stage() -> None:
        StageProgress("fit", "windmill")(10, 10, {})

    @flow
    def variants() -> None:
        for variant in ("m-4", "m-8"):
            with artifact_scope(variant):
                fit_stage()

    variants()
    keys = ["fit-windmill-progress-m-4", "fit-windmill-progress-m-8"]
    with get_client(sync_client=True) as client:
        found = client.read_artifacts(artifact_filter=ArtifactFilter(key=ArtifactFilterKey(any_=keys)))
    assert {a.key for a in found} == set(keys)
    assert all(a.data == 100.0 for a in found)


def test_scopes_nest_and_end():
    assert artifact_key("metrics", "Paper_Windmill") == "metrics-paper-windmill"
    with artifact_scope("components", "full"):
        with artifact_scope("x"):
            assert artifact_key("fit", "a") == "fit-a-components-full-x"
        assert artifact_key("fit", "a") == "fit-a-components-full"
    assert artifact_key("fit", "a") == "fit-a"
