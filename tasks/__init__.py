"""Thin Prefect tasks, one per stage: load artifacts, call pastel_core, save,
return a pydantic manifest."""

import logging

# Stage progress (``pastel.progress``) and the library's records (``pastel_core``) are INFO. In a flow run
# started by a worker nothing else gives these loggers a level, so Python's WARNING default would drop the
# records before Prefect's API handler (PREFECT_LOGGING_EXTRA_LOGGERS) sends them to the run's logs.
for _name in ("pastel", "pastel_core"):
    if logging.getLogger(_name).level == logging.NOTSET:
        logging.getLogger(_name).setLevel(logging.INFO)
