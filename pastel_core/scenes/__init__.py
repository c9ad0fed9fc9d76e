"""Scenes: recognise a dataset folder, read it in pastel's conventions, and
ingest it into the artifact store."""
