"""Retries of what a rerun would fix: a transient failure of the machine, not of the scene.

A stage task (``tasks.caching.bind_to_store``) and a dataset job's scene task retry an error the operating
system raised (``OSError``: a storage hiccup, a dropped connection, a timeout), twice for a stage, once for a
scene, after a pause. They never retry one of pastel's typed errors (``SceneError``, ``ConfigError``,
``ArtifactError``, ...): those say what is wrong with the input and would fail the same way again. A retried
scene re-runs its flow with every completed stage a cache hit, so it costs little more than the stage that
failed.
"""

from prefect import Task
from prefect.client.schemas.objects import TaskRun
from prefect.states import State

from pastel_core.errors import PastelError

STAGE_RETRIES = 2
SCENE_RETRIES = 1
#: Seconds before each retry of a stage (a storage volume or a server coming back).
RETRY_DELAYS = [5, 30]


def is_transient(exc: BaseException | None) -> bool:
    """An error a rerun may not meet again: raised by the operating system, and not one of pastel's own."""
    return isinstance(exc, OSError) and not isinstance(exc, PastelError)


def transient_failure(task: Task, task_run: TaskRun, state: State) -> bool:
    """Prefect's ``retry_condition_fn``: retry the task run only when it failed on a transient error."""
    try:
        exc = state.result(raise_on_failure=False)
    except Exception:  # noqa: BLE001  (a result that cannot be read is no reason to retry)
        return False
    return is_transient(exc if isinstance(exc, BaseException) else None)
