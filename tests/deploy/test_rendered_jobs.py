"""The jobs the Docker and Kubernetes workers would start, rendered offline by the workers' own code
(prefect-docker, prefect-kubernetes) from the pool's job template and deploy/prefect.yaml's job variables,
the way a worker prepares a flow run: namespace, volume claims, GPU, image, user, command and environment."""

import asyncio
import json
import uuid
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
ENV = {"PASTEL_IMAGE": "registry.example.org/pastel:cuda", "PASTEL_DATA": "/srv/datasets",
       "PASTEL_RESULTS": "/srv/pastel"}


def _job_variables(deployment: str, monkeypatch) -> dict:
    """The deployment's job variables as ``prefect deploy`` stores them (``{{ $VAR }}`` read from the environment)."""
    from prefect.utilities.templating import apply_values

    for key, value in ENV.items():
        monkeypatch.setenv(key, value)
    spec = yaml.safe_load((ROOT / "deploy" / "prefect.yaml").read_text())
    (entry,) = [d for d in spec["deployments"] if d["name"] == deployment]
    return apply_values(entry["work_pool"]["job_variables"], {})


class _NoServer:
    """The API client the preparation may ask for block documents and variables: these templates refer to
    none, so it is never asked (and no Prefect server is needed)."""

    def __getattr__(self, name: str):
        raise AssertionError(f"the job template asked Prefect's API ({name})")


def _prepared(configuration_cls, template: dict, values: dict):
    from prefect.client.schemas.objects import FlowRun

    configuration = asyncio.run(configuration_cls.from_template_and_values(template, values, client=_NoServer()))
    configuration.prepare_for_flow_run(FlowRun(flow_id=uuid.uuid4(), name="nightly-owl"))
    return configuration


def _kubernetes_resources() -> tuple[set[str], set[str]]:
    """The namespaces and claim names deploy/kubernetes/volumes.yaml creates."""
    docs = list(yaml.safe_load_all((ROOT / "deploy" / "kubernetes" / "volumes.yaml").read_text()))
    return {d["metadata"]["namespace"] for d in docs}, {d["metadata"]["name"] for d in docs}


@pytest.mark.parametrize("deployment", ["dataset-kubernetes", "nightly-kubernetes"])
def test_the_kubernetes_job_runs_where_its_volumes_are(deployment, monkeypatch):
    from prefect_kubernetes.worker import KubernetesWorkerJobConfiguration

    template = json.loads((ROOT / "deploy" / "kubernetes" / "base-job-template.json").read_text())
    job = _prepared(KubernetesWorkerJobConfiguration, template, _job_variables(deployment, monkeypatch))
    manifest = job.job_manifest
    namespaces, claims = _kubernetes_resources()
    assert namespaces == {"pastel"}
    assert job.namespace == manifest["metadata"]["namespace"] == "pastel"
    worker_values = yaml.safe_load((ROOT / "deploy" / "kubernetes" / "worker-values.yaml").read_text())
    assert ".pastel.svc." in worker_values["worker"]["selfHostedServerApiConfig"]["apiUrl"]

    pod = manifest["spec"]["template"]["spec"]
    (container,) = pod["containers"]
    volumes = {v["name"]: v for v in pod["volumes"]}
    mounts = {m["mountPath"]: m for m in container["volumeMounts"]}
    mounted = {path: volumes[m["name"]]["persistentVolumeClaim"]["claimName"]
               for path, m in mounts.items() if "persistentVolumeClaim" in volumes[m["name"]]}
    assert mounted == {"/data": "pastel-data", "/results": "pastel-results"}
    assert set(mounted.values()) == claims
    assert mounts["/data"]["readOnly"] and volumes["data"]["persistentVolumeClaim"]["readOnly"]
    assert container["resources"]["limits"]["nvidia.com/gpu"] == 1
    assert container["image"] == ENV["PASTEL_IMAGE"]
    assert pod["securityContext"]["runAsNonRoot"] and pod["securityContext"]["runAsUser"] == 1000
    assert pod["restartPolicy"] == "Never"
    # the worker's command, which the image's entrypoint runs as given (tests/deploy/test_docker.py)
    assert container["args"] == ["prefect", "flow-run", "execute"]
    env = {e["name"]: e.get("value") for e in container["env"]}
    assert env["PREFECT__FLOW_RUN_ID"] and env["PREFECT_LOGGING_EXTRA_LOGGERS"] == "pastel,pastel_core"
    # Kubernetes starts a preempted pod again; the worker then lets the run go instead of failing it
    assert manifest["spec"]["backoffLimit"] == 2
    assert env["PREFECT_FLOW_RUN_EXECUTE_SIGTERM_BEHAVIOR"] == "relinquish"


def test_a_job_variable_moves_the_kubernetes_job(monkeypatch):
    from prefect_kubernetes.worker import KubernetesWorkerJobConfiguration

    template = json.loads((ROOT / "deploy" / "kubernetes" / "base-job-template.json").read_text())
    values = {**_job_variables("nightly-kubernetes", monkeypatch), "gpu_count": 2, "backoff_limit": 0,
              "namespace": "research"}
    job = _prepared(KubernetesWorkerJobConfiguration, template, values)
    (container,) = job.job_manifest["spec"]["template"]["spec"]["containers"]
    assert job.job_manifest["metadata"]["namespace"] == "research"
    assert container["resources"]["limits"]["nvidia.com/gpu"] == 2
    env = {e["name"]: e.get("value") for e in container["env"]}
    assert env["PREFECT_FLOW_RUN_EXECUTE_SIGTERM_BEHAVIOR"] == "reschedule"


@pytest.mark.parametrize("deployment", ["dataset-docker", "nightly-docker"])
def test_the_docker_container_mounts_data_and_results(deployment, monkeypatch):
    from prefect_docker.worker import DockerWorker, DockerWorkerJobConfiguration

    job = _prepared(DockerWorkerJobConfiguration, DockerWorker.get_default_base_job_template(),
                    _job_variables(deployment, monkeypatch))
    assert job.image == ENV["PASTEL_IMAGE"]
    assert sorted(job.volumes) == ["/srv/datasets:/data:ro", "/srv/pastel:/results"]
    assert job.command == "prefect flow-run execute"
    assert job.env["PREFECT__FLOW_RUN_ID"]
    assert job.env["PREFECT_LOGGING_EXTRA_LOGGERS"] == "pastel,pastel_core"
    assert job.env["DO_NOT_TRACK"] == "1" and job.env["PREFECT_SERVER_ANALYTICS_ENABLED"] == "false"
