"""deploy/prefect.yaml and the Kubernetes job template: they parse, every entrypoint imports, every
deployment's parameters validate against its flow, and the template's placeholders are all defined."""

import json
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
POOLS = {"pastel-process", "pastel-docker", "pastel-kubernetes"}


def _deployments():
    return yaml.safe_load((ROOT / "deploy" / "prefect.yaml").read_text())["deployments"]


def test_every_deployment_loads_and_its_parameters_validate():
    from prefect.flows import load_flow_from_entrypoint

    deployments = _deployments()
    assert {d["work_pool"]["name"] for d in deployments} == POOLS
    flows = {}
    for d in deployments:
        path, name = d["entrypoint"].split(":")
        assert (ROOT / path).is_file(), d["entrypoint"]
        if d["entrypoint"] not in flows:
            flows[d["entrypoint"]] = load_flow_from_entrypoint(f"{ROOT / path}:{name}")
        flow = flows[d["entrypoint"]]
        validated = flow.validate_parameters(d["parameters"])
        assert set(validated) >= {"root", "out", "store"}
        with pytest.raises(Exception, match="scenes_at_once"):  # what Prefect does at every run, too
            flow.validate_parameters({**d["parameters"], "job": {"scenes_at_once": 0}})
    assert {f.name for f in flows.values()} == {"reconstruct-dataset", "benchmark"}


def test_the_nightly_benchmarks_are_scheduled_and_never_overlap():
    from prefect.client.schemas.schedules import CronSchedule

    nightly = [d for d in _deployments() if d["entrypoint"].endswith(":benchmark")]
    assert {d["work_pool"]["name"] for d in nightly} == POOLS
    for d in nightly:
        (schedule,) = d["schedules"]
        CronSchedule(cron=schedule["cron"], timezone=schedule["timezone"])  # raises when malformed
        assert d["concurrency_limit"] == 1 and d["parameters"]["history"]
    on_demand = [d for d in _deployments() if d["entrypoint"].endswith(":reconstruct_dataset")]
    assert on_demand and not any(d.get("schedules") for d in on_demand)


def test_kubernetes_template_requests_a_gpu_and_mounts_the_storage():
    template = json.loads((ROOT / "deploy" / "kubernetes" / "base-job-template.json").read_text())
    used = set(re.findall(r"{{\s*(\w+)\s*}}", json.dumps(template["job_configuration"])))
    defined = set(template["variables"]["properties"])
    assert used <= defined, used - defined
    pod = template["job_configuration"]["job_manifest"]["spec"]["template"]["spec"]
    (container,) = pod["containers"]
    assert container["resources"]["limits"]["nvidia.com/gpu"] == "{{ gpu_count }}"
    assert {m["mountPath"] for m in container["volumeMounts"]} >= {"/data", "/results"}
    claims = {v["name"]: v.get("persistentVolumeClaim", {}) for v in pod["volumes"]}
    assert claims["data"]["readOnly"] and claims["results"]["claimName"] == "{{ results_claim }}"
    assert pod["securityContext"]["runAsNonRoot"] and pod["securityContext"]["runAsUser"] != 0


def test_every_yaml_file_of_deploy_parses():
    files = sorted((ROOT / "deploy").rglob("*.yaml"))
    assert len(files) >= 3
    for file in files:
        assert all(doc for doc in yaml.safe_load_all(file.read_text())), file
