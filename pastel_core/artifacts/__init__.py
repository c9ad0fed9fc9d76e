"""Artifacts: the small, frozen pydantic manifests that stages exchange.

They live in an importable module because Prefect's JSON serializer records
each model's qualified class name.
"""
