"""pastel's own log records reach Prefect's API, attached to their run, so the UI shows them: stage progress
(the ``pastel`` logger) and the library (``pastel_core``), with the logging settings pastel runs under."""

import logging
import time
import uuid


def test_progress_and_library_logs_reach_the_run_in_prefect():
    from prefect import flow, get_client, task
    from prefect.client.schemas.filters import LogFilter, LogFilterFlowRunId
    from prefect.context import get_run_context
    from prefect.logging.handlers import APILogWorker

    from tasks.progress import StageProgress

    marker = uuid.uuid4().hex

    @task
    def stage() -> None:
        StageProgress("fit", marker)(10, 10, {"rgb": 0.25})
        logging.getLogger("pastel_core.fit.stage").info("fitted %s", marker)

    @flow
    def run() -> uuid.UUID:
        stage()
        return get_run_context().flow_run.id

    flow_run_id = run()
    APILogWorker.drain_all(timeout=30)
    ours = {}
    with get_client(sync_client=True) as client:
        for _ in range(60):  # the server writes the logs it was sent a moment later
            logs = client.read_logs(LogFilter(flow_run_id=LogFilterFlowRunId(any_=[flow_run_id])))
            ours = {log.name: log for log in logs if marker in log.message}
            if len(ours) == 2:
                break
            time.sleep(0.5)
    assert set(ours) == {"pastel.progress", "pastel_core.fit.stage"}
    assert all(log.task_run_id is not None for log in ours.values())
