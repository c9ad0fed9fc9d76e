"""Flows and the ``pastel`` CLI. Importing this package does not import
Prefect, so the CLI can configure Prefect's environment first."""
