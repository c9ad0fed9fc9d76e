"""Thin Prefect tasks, one per stage: load artifacts, call pastel_core, save,
return a pydantic manifest."""
