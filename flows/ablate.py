"""``ablate``: the paper's ablation tables on one scene.

Every variant is ``reconstruct_scene`` with a few overrides, into
``out/<group>-<variant>/``, all on one store: stages a variant does not
change are cache hits (an epsilon sweep re-runs refine, render and
evaluate). Variants equal to one already run (the default row of each sweep
is the full model) are not run again. Writes ``out/ablation.{json,md}``.
"""

import json
import re
from pathlib import Path

from prefect import flow, get_run_logger
from prefect.artifacts import create_markdown_artifact

from flows.reconstruct import reconstruct_scene
from flows.runner import one_line
from pastel_core.artifacts.jobs import AblationRow, AblationTable, SceneStatus
from pastel_core.artifacts.report import RunReport
from pastel_core.fileio.atomic import atomic_write_text
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.ablation import ABLATE_GROUPS, ablation_markdown, orderings, paper_row, select_variants
from pastel_core.jobs.benchmark import params_digest
from pastel_core.params import ReconstructParams, with_overrides
from tasks.publish import artifact_key, artifact_scope


def _slug(*parts: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", "-".join(parts).lower()).strip("-")


def _report(run_dir: Path) -> RunReport | None:
    try:
        return RunReport.model_validate_json((run_dir / "report.json").read_text())
    except (OSError, ValueError):
        return None


@flow(name="ablate", flow_run_name="ablate-{scene.name}", validate_parameters=True)
def ablate(
    scene: Path, out: Path, store: StoreSpec,
    params: ReconstructParams = ReconstructParams(),  # noqa: B008
    groups: tuple[str, ...] = ABLATE_GROUPS,
) -> AblationTable:
    """The ablation tables of ``groups`` (components, M, L, epsilon, depth noise, pose noise) on ``scene``."""
    logger = get_run_logger()
    runs: dict[str, tuple[Path, RunReport | None, str | None]] = {}
    rows = []
    for variant in select_variants(groups):
        variant_params = with_overrides(params, variant.overrides, origin=f"ablation variant {variant.name!r}")
        key = params_digest(variant_params.model_dump(mode="json"))
        if key not in runs:
            run_dir = Path(out) / _slug(variant.group, variant.name)
            logger.info("ablation %s / %s: %s", variant.group, variant.name, variant.overrides or "defaults")
            try:
                with artifact_scope(run_dir.name):  # each variant's figures, metrics and report keep their own
                    report = reconstruct_scene(scene=scene, out=run_dir, store=store, params=variant_params)
                error = None
            except Exception as exc:  # one failing variant must not stop the table
                report, error = _report(run_dir), one_line(exc)
                logger.warning("ablation %s / %s failed: %s", variant.group, variant.name, error)
            runs[key] = (run_dir, report, error)
        run_dir, report, error = runs[key]
        ok = error is None and report is not None and report.status == "completed"
        rows.append(AblationRow(
            group=variant.group, variant=variant.name, overrides=variant.overrides,
            status=SceneStatus.COMPLETED if ok else SceneStatus.FAILED, error=None if ok else error,
            run_dir=str(run_dir), metrics=report.metrics if ok else {}, paper=paper_row(variant),
            reran=tuple(s.name for s in report.stages if not s.cache_hit) if report else ()))
    name = Path(scene).name
    table = AblationTable(scene=name, rows=tuple(rows), orderings=tuple(orderings(rows)),
                          markdown=ablation_markdown(name, rows))
    markdown = table.markdown + "\n## Orderings\n\n" + "\n".join(f"- {o}" for o in table.orderings) + "\n"
    atomic_write_text(Path(out) / "ablation.json", json.dumps(table.model_dump(mode="json"), indent=2, sort_keys=True))
    atomic_write_text(Path(out) / "ablation.md", markdown)
    create_markdown_artifact(markdown=markdown, key=artifact_key("ablation", name), description=f"ablations of {name}")
    return table
