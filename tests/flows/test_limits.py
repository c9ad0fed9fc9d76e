"""The heavy stages of concurrent pastel flows share one global concurrency limit on a shared Prefect server
(the test harness's server stands for one): two flows on one slot never compute at the same time; the
limit is created once, keeps the operator's size unless told one, and outlives the flows. On pastel's
embedded server each flow takes a private limit that is gone at its end (flows/limits.py)."""

import inspect
import threading
import time
import uuid

import pytest


def _two_flows_at_once(name: str, slots: int | None, hold: float = 0.6,
                       meet: bool = False) -> list[tuple[float, float]]:
    """Two flows started together, each with one heavy stage body that holds its slot ``hold`` seconds;
    returns the bodies' (start, end) times. With ``meet``, each body also waits inside its slot until the
    other is inside its own, which only two slots allow (the overlap then does not depend on how fast a
    loaded machine grants the second slot)."""
    from prefect import flow

    from flows.limits import heavy_limit
    from tasks.slots import stage_body, stage_times

    spans, lock, both_ready = [], threading.Lock(), threading.Barrier(2, timeout=60)
    both_inside = threading.Barrier(2, timeout=60)

    @flow
    def job() -> None:
        with heavy_limit(name, slots) as limit, stage_times(limit):
            both_ready.wait()  # both flows are running: their bodies ask for a slot together
            with stage_body(heavy=True):
                start = time.monotonic()
                if meet:
                    both_inside.wait()
                time.sleep(hold)
                with lock:
                    spans.append((start, time.monotonic()))

    threads = [threading.Thread(target=job) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert len(spans) == 2
    return sorted(spans)


def _limit(name: str):
    from prefect import get_client
    from prefect.exceptions import ObjectNotFound

    with get_client(sync_client=True) as client:
        try:
            return client.read_global_concurrency_limit_by_name(name)
        except ObjectNotFound:
            return None


def test_two_flows_on_one_slot_never_compute_together(prefect_harness):
    from flows.limits import on_shared_server

    assert on_shared_server()
    name = f"pastel-heavy-{uuid.uuid4().hex[:6]}"
    (a0, a1), (b0, b1) = _two_flows_at_once(name, None)
    assert b0 >= a1  # the second waited for the first's slot
    limit = _limit(name)
    assert limit is not None and limit.limit == 1 and limit.active_slots == 0  # created once, kept, released

    (a0, a1), (b0, b1) = _two_flows_at_once(name, 2, meet=True)  # told two slots (two GPUs): they overlap
    assert b0 < a1 and _limit(name).limit == 2
    _two_flows_at_once(name, None, hold=0.1)
    assert _limit(name).limit == 2  # without a size, the operator's stays


def test_the_embedded_server_gives_each_flow_a_private_limit(prefect_harness, monkeypatch):
    from prefect.settings import get_current_settings

    from flows.environment import LOCAL_SERVER_ENV
    from flows.limits import heavy_limit, on_shared_server

    monkeypatch.setenv(LOCAL_SERVER_ENV, get_current_settings().api.url)
    assert not on_shared_server()
    name = f"pastel-heavy-{uuid.uuid4().hex[:6]}"
    with heavy_limit(name) as private:
        assert private.startswith(name + "-") and _limit(private).limit == 1 and _limit(name) is None
        with heavy_limit(private) as inner:  # a dataset job's scene: the job's own limit
            assert inner == private
        assert _limit(private) is not None
    assert _limit(private) is None  # nothing left behind
    with heavy_limit(None, 2) as private:  # a Kubernetes job: private wherever it runs
        assert _limit(private).limit == 2


@pytest.mark.parametrize("entry", ["reconstruct_scene", "reconstruct_dataset", "benchmark"])
def test_every_flow_takes_the_one_named_limit_by_default(entry):
    from flows.benchmark import benchmark
    from flows.dataset import reconstruct_dataset
    from flows.reconstruct import reconstruct_scene
    from pastel_core.jobs.dataset import HEAVY_LIMIT, DatasetJobConfig

    fn = {"reconstruct_scene": reconstruct_scene, "reconstruct_dataset": reconstruct_dataset,
          "benchmark": benchmark}[entry].fn
    parameters = inspect.signature(fn).parameters
    if "heavy_limit" in parameters:
        assert parameters["heavy_limit"].default == HEAVY_LIMIT
    else:
        assert parameters["job"].default.heavy_limit == HEAVY_LIMIT == DatasetJobConfig().heavy_limit
    assert HEAVY_LIMIT == "pastel-heavy"
