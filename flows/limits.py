"""The global concurrency limit that bounds pastel's heavy stages (prior, fit, refine, render): one 4DGS fit
per GPU, over every pastel flow that shares a Prefect server.

On a Prefect server (``PREFECT_API_URL``, a deployment's flow run) every flow takes slots of one named limit,
``pastel-heavy`` unless the job names another (one per work pool: ``deploy/prefect.yaml``). A flow creates it
with one slot when it is missing and resizes it only when told a size (``heavy_at_once``); otherwise its size
is the operator's (``prefect gcl create pastel-heavy --limit N``, N the GPUs of the machine or Docker host).
It is never deleted. The server hands back the slots of a run that died when their lease expires. A job
whose limit is None takes a limit private to it: a Kubernetes pod, whose GPUs are its own.

On pastel's embedded server (no ``PREFECT_API_URL``: ``pastel run`` and ``pastel dataset`` on one machine) the
flow uses the limit an enclosing flow of this process made (a dataset job passes its own to its scenes),
else a limit private to the flow, deleted at its end. An embedded server keeps its slot leases in memory
and never reclaims expired ones, so a slot held by a killed run would stay taken in the work folder's
database and block every later run; a private limit leaves nothing behind.
"""

import contextlib
import logging
import os
import uuid
from collections.abc import Iterator

from prefect.client.orchestration import get_client
from prefect.client.schemas.actions import GlobalConcurrencyLimitCreate, GlobalConcurrencyLimitUpdate
from prefect.exceptions import ObjectAlreadyExists, ObjectNotFound
from prefect.settings import get_current_settings

from flows.environment import LOCAL_SERVER_ENV
from pastel_core.jobs.dataset import HEAVY_LIMIT

log = logging.getLogger("pastel.limits")


def on_shared_server() -> bool:
    """True when this process talks to a Prefect server other flows share (not pastel's embedded one)."""
    url = get_current_settings().api.url
    return bool(url) and url != os.environ.get(LOCAL_SERVER_ENV)


def _ensure(client, name: str, slots: int | None) -> int:
    """The limit ``name``, created with ``slots`` (else 1) when missing, resized when ``slots`` is given;
    returns its size. Safe when two flows create it at once."""
    try:
        limit = client.read_global_concurrency_limit_by_name(name)
    except ObjectNotFound:
        try:
            client.create_global_concurrency_limit(GlobalConcurrencyLimitCreate(name=name, limit=slots or 1))
            return slots or 1
        except ObjectAlreadyExists:
            limit = client.read_global_concurrency_limit_by_name(name)
    if slots is not None and limit.limit != slots:
        client.update_global_concurrency_limit(name, GlobalConcurrencyLimitUpdate(limit=slots))
        return slots
    return limit.limit


def _resolve(client, name: str | None, slots: int | None) -> tuple[str, bool]:
    """(the limit a flow's heavy stages take, whether it is private to the flow and to be deleted after)."""
    if name is not None and on_shared_server():
        size = _ensure(client, name, slots)
        log.info("heavy stages take slots of %s (%d at once)", name, size)
        return name, False
    if name is not None:
        try:
            client.read_global_concurrency_limit_by_name(name)
            return name, False  # an enclosing flow's private limit
        except ObjectNotFound:
            pass
    private = f"{name or HEAVY_LIMIT}-{uuid.uuid4().hex[:8]}"
    client.upsert_global_concurrency_limit_by_name(private, slots or 1)
    return private, True


@contextlib.contextmanager
def heavy_limit(name: str | None, slots: int | None = None) -> Iterator[str]:
    """For the length of a flow: the name of the limit its heavy stages take slots of (module docstring).
    ``name`` None: a limit private to the flow wherever it runs (a Kubernetes pod's own GPUs)."""
    with get_client(sync_client=True) as client:
        limit, private = _resolve(client, name, slots)
    try:
        yield limit
    finally:
        if private:
            with get_client(sync_client=True) as client, contextlib.suppress(ObjectNotFound):
                client.delete_global_concurrency_limit_by_name(limit)
