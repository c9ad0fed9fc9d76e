from pathlib import Path

from pastel_core.artifacts.schema_doc import DOCUMENTED, render

DOC = Path(__file__).resolve().parents[2] / "docs" / "artifacts.md"


def test_artifacts_doc_is_current():
    assert DOC.read_text() == render(), (
        "docs/artifacts.md is stale: python -m pastel_core.artifacts.schema_doc > docs/artifacts.md")


def test_every_field_is_described():
    missing = [f"{m.__name__}.{n}" for m in DOCUMENTED for n, f in m.model_fields.items()
               if not f.description and n not in ("schema_version", "source", "stats")]
    assert not missing
