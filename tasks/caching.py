"""Cache keys that make resuming honest.

A stage's key = its inputs (small manifests carrying content digests, and its
stage config, less the fields marked ``NOT_IN_CACHE_KEY``) + the code version
of the ``pastel_core`` packages it runs + the content of the local model files
its config reads + the versions of the libraries whose results it keeps (and,
for the Gaussian stages, the device and rasterizer it computes on).
No ``RUN_ID``: a new run of the same job reuses every completed stage.
Results and cache records are stored as JSON inside the artifact store, never
in the user's home directory, or at ``store.results_url`` (an fsspec location
that every worker reaches: S3, GCS, ...) through Prefect's
``RemoteFileSystem`` block.
"""

import functools
import hashlib
import json
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from prefect import Task
from prefect.cache_policies import INPUTS, CachePolicy
from prefect.context import TaskRunContext
from prefect.filesystems import RemoteFileSystem
from prefect.settings import PREFECT_API_URL
from pydantic import BaseModel

from pastel_core.fileio.atomic import atomic_write_text
from pastel_core.fileio.fingerprint import model_files_fingerprint
from pastel_core.fileio.store import StoreSpec
from pastel_core.stages import NOT_IN_CACHE_KEY, stage_code_version
from tasks.retries import RETRY_DELAYS, STAGE_RETRIES, transient_failure

#: Task arguments that say where to write, not what to compute.
LOCATION_ARGS = ("store",)


@dataclass
class StageCodeVersion(CachePolicy):
    """Adds a stage's ``pastel_core`` code version to the cache key."""

    stage: str = ""

    def compute_key(self, task_ctx: TaskRunContext, inputs: dict[str, Any],
                    flow_parameters: dict[str, Any], **kwargs: Any) -> str | None:
        return f"{self.stage}:{stage_code_version(self.stage)}"


#: Stages whose results depend on the device and rasterizer they computed on.
GAUSSIAN_STAGES = ("fit", "refine", "render")


@dataclass
class ComputeTarget(CachePolicy):
    """Adds what a Gaussian stage computes on (``pastel_core.gaussians.model.compute_target``: the resolved
    device and rasterizer, torch's and gsplat's versions) to the cache key, from the ``device`` and
    ``backend`` of its configs (the fit's config for the fit and the refinement, the render's for the render;
    a config without them counts as ``auto``)."""

    def compute_key(self, task_ctx: TaskRunContext, inputs: dict[str, Any],
                    flow_parameters: dict[str, Any], **kwargs: Any) -> str | None:
        from pastel_core.fit.config import FitConfig
        from pastel_core.gaussians.model import compute_target
        from pastel_core.render.stage import RenderConfig

        configs = [v for v in inputs.values() if isinstance(v, FitConfig | RenderConfig)]
        fit = next((c for c in configs if isinstance(c, FitConfig)), None)
        device = fit.device if fit is not None else next((c.device for c in configs), "auto")
        return compute_target(device, fit.backend if fit is not None else "auto")


def keyed(value: Any) -> Any:
    """``value`` as its cache key sees it: a pydantic model with every field marked ``NOT_IN_CACHE_KEY`` set
    to its default (nested models too); anything else as it is."""
    if not isinstance(value, BaseModel):
        return value
    update = {}
    for name, field in type(value).model_fields.items():
        if field.json_schema_extra == NOT_IN_CACHE_KEY:
            update[name] = field.get_default(call_default_factory=True)
        elif isinstance(sub := getattr(value, name), BaseModel) and (seen := keyed(sub)) is not sub:
            update[name] = seen
    return value.model_copy(update=update) if update else value


_ARGUMENTS = functools.reduce(lambda policy, arg: policy - arg, LOCATION_ARGS, INPUTS)


@dataclass
class KeyedInputs(CachePolicy):
    """Prefect's ``INPUTS`` over the task's arguments but ``LOCATION_ARGS``, each as ``keyed`` sees it."""

    def compute_key(self, task_ctx: TaskRunContext, inputs: dict[str, Any],
                    flow_parameters: dict[str, Any], **kwargs: Any) -> str | None:
        return _ARGUMENTS.compute_key(task_ctx, {k: keyed(v) for k, v in inputs.items()}, flow_parameters,
                                      **kwargs)


@dataclass
class ModelFiles(CachePolicy):
    """The content of the local model files the task's configs read (their ``model_files()``: weights, model
    code, LPIPS's weights or their absence), whatever path they lie at; None when they read none."""

    def compute_key(self, task_ctx: TaskRunContext, inputs: dict[str, Any],
                    flow_parameters: dict[str, Any], **kwargs: Any) -> str | None:
        files = {f"{arg}.{name}": path for arg, value in sorted(inputs.items()) if hasattr(value, "model_files")
                 for name, path in value.model_files().items()}
        return model_files_fingerprint(files) if files else None


#: Libraries whose results a stage keeps (distribution names; the first one installed counts).
STAGE_LIBRARIES: dict[str, tuple[tuple[str, ...], ...]] = {
    "estimate": (("pycolmap",), ("opencv-python-headless", "opencv-python", "opencv-contrib-python")),
    "expand": (("open3d-cpu", "open3d"),),
}


def library_versions(stage: str) -> str | None:
    """``name=version`` of each of the stage's ``STAGE_LIBRARIES`` (``name=none`` when not installed)."""
    parts = []
    for names in STAGE_LIBRARIES.get(stage, ()):
        found = "none"
        for name in names:
            try:
                found = version(name)
                break
            except PackageNotFoundError:
                continue
        parts.append(f"{names[0]}={found}")
    return ",".join(parts) or None


@dataclass
class LibraryVersions(CachePolicy):
    stage: str = ""

    def compute_key(self, task_ctx: TaskRunContext, inputs: dict[str, Any],
                    flow_parameters: dict[str, Any], **kwargs: Any) -> str | None:
        return library_versions(self.stage)


def stage_cache_policy(stage: str) -> CachePolicy:
    policy = KeyedInputs() + StageCodeVersion(stage=stage) + ModelFiles() + LibraryVersions(stage=stage)
    return policy + ComputeTarget() if stage in GAUSSIAN_STAGES else policy


@functools.cache
def _remote(url: str, kind: str, api_url: str | None) -> RemoteFileSystem:
    """``url/prefect/<kind>`` as a ``RemoteFileSystem`` block saved on the API server (Prefect refuses unsaved
    result storage); one per URL, server and process."""
    block = RemoteFileSystem(basepath=f"{url.rstrip('/')}/prefect/{kind}")
    block.save(f"pastel-{kind}-{hashlib.sha256(url.encode()).hexdigest()[:12]}", overwrite=True)
    return block


def results_dir(store: StoreSpec) -> Path | RemoteFileSystem:
    if store.results_url:
        return _remote(store.results_url, "results", PREFECT_API_URL.value())
    return Path(store.root) / "prefect" / "results"


def cache_keys_dir(store: StoreSpec) -> Path | RemoteFileSystem:
    if store.results_url:
        return _remote(store.results_url, "cache-keys", PREFECT_API_URL.value())
    return Path(store.root) / "prefect" / "cache-keys"


def follow_moved_store(store: StoreSpec, key: str) -> bool:
    """Point the cache record ``key`` at its result in this store when the store was copied or moved.

    Prefect's cache record (``prefect/cache-keys/<key>``, the result's metadata as JSON) names the result
    by absolute path, and reading a record that points to where the store used to be fails ("outside of
    the base path"). The results folder is flat, so the result is the file of the same name in this
    store's: the record is rewritten (atomically) to say so. Remote results (``results_url``) keep
    relative keys and need nothing. True when the record was rewritten."""
    if store.results_url:
        return False
    record = cache_keys_dir(store) / key
    try:
        metadata = json.loads(record.read_text())
        old = Path(metadata["storage_key"])
    except (OSError, ValueError, KeyError, TypeError):
        return False  # no record, or not one of these: Prefect decides
    results = results_dir(store).resolve()
    moved = old.is_absolute() and old.parent.parts[-2:] == ("prefect", "results") and old.parent != results
    if not moved or not (results / old.name).is_file():
        return False
    metadata["storage_key"] = str(results / old.name)
    atomic_write_text(record, json.dumps(metadata))
    return True


def bind_to_store(task: Task, stage: str, store: StoreSpec, refresh: bool = False) -> Task:
    """The task with its results and cache records kept in ``store``, retried on transient errors
    (``tasks/retries.py``)."""
    return task.with_options(
        cache_policy=stage_cache_policy(stage).configure(key_storage=cache_keys_dir(store)),
        result_storage=results_dir(store),
        result_serializer="json",
        persist_result=True,
        refresh_cache=refresh,
        retries=STAGE_RETRIES,
        retry_delay_seconds=RETRY_DELAYS,
        retry_condition_fn=transient_failure,
    )
