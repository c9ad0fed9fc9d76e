"""The task runner a dataset job's scenes run on, chosen by ``DatasetJobConfig.runner``.

- ``thread``: a thread pool in the flow's process (the default; one machine).
- ``process``: a local process pool (``ProcessPoolTaskRunner``).
- ``dask``: prefect-dask's ``DaskTaskRunner``, on an existing scheduler
  (``dask_address``) or on a local cluster of ``workers`` single-threaded
  processes bound to loopback, with no dashboard.
- ``ray``: prefect-ray's ``RayTaskRunner``, on an existing cluster
  (``ray_address``) or a local Ray of ``workers`` CPUs, with no dashboard.

Every runner but ``thread`` runs scenes in other processes; those must reach
the same Prefect API (``PREFECT_API_URL``), or each starts a temporary server
of its own: the CLI starts one local server
for them (``flows.environment.shared_server``); on a cluster it is the
deployment's server. prefect-dask and prefect-ray are optional extras
(``pip install 'pastel[dask]'``, ``'pastel[ray]'``); a missing one is an
error that names the extra.
"""

import importlib

from prefect.task_runners import ProcessPoolTaskRunner, TaskRunner, ThreadPoolTaskRunner

from pastel_core.errors import ConfigError
from pastel_core.jobs.dataset import DatasetJobConfig


def _extra(module: str, extra: str):
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ConfigError(f"job.runner={extra!r} needs {module.replace('_', '-')}: pip install 'pastel[{extra}]' "
                          f"({err})") from err


def task_runner(job: DatasetJobConfig) -> TaskRunner:
    """A fresh task runner for ``job`` (enter it with ``with``)."""
    if job.runner == "thread":
        return ThreadPoolTaskRunner(max_workers=job.scenes_at_once)
    if job.runner == "process":
        return ProcessPoolTaskRunner(max_workers=min(job.worker_count, job.scenes_at_once))
    if job.runner == "dask":
        prefect_dask = _extra("prefect_dask", "dask")
        if job.dask_address:
            return prefect_dask.DaskTaskRunner(address=job.dask_address)
        return prefect_dask.DaskTaskRunner(
            cluster_class="distributed.LocalCluster",
            cluster_kwargs={"n_workers": job.worker_count, "threads_per_worker": 1, "processes": True,
                            "host": "127.0.0.1", "dashboard_address": None})
    prefect_ray = _extra("prefect_ray", "ray")
    if job.ray_address:
        return prefect_ray.RayTaskRunner(address=job.ray_address)
    return prefect_ray.RayTaskRunner(init_kwargs={"num_cpus": job.worker_count, "include_dashboard": False})
