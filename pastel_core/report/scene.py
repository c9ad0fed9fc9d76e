"""``RUN/report.html``: one scene's run, section by section, from its artifacts only.

Each section reads one stage's manifest; a stage that failed or never ran leaves its section
saying so. Pictures the run already wrote (``figures/``, ``error_maps/``) are linked where they
are; the report's own (frame strips, trajectory videos, validation triplets) go to
``RUN/report_files/``.
"""

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pastel_core.artifacts.evaluate import EvaluationArtifact, SplitScore
from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.gaussians import GaussianSceneArtifact, RenderArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.prior import PriorArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.evaluate.holdout import CAVEAT, HOLDOUT
from pastel_core.evaluate.stage import PASTEL_BACKGROUND
from pastel_core.evaluate.table import format_metric, metric_order, split_tables
from pastel_core.fileio.images import read_png
from pastel_core.fileio.video import read_video
from pastel_core.report.load import RunFolder, load_run
from pastel_core.report.media import MediaFolder, display_size, for_display, side_by_side
from pastel_core.report.render import Metric, render_page, slug
from pastel_core.report.viewer import ViewerData, write_viewer

log = logging.getLogger(__name__)

#: Frames shown of the input video, and validation frames shown per split.
STRIP_FRAMES = 8
VALIDATION_FRAMES = 6


@dataclass
class Figure:
    src: str
    caption: str


@dataclass
class Section:
    """What the template shows for one part of the pipeline; ``missing`` says why it is empty."""

    missing: str | None = None
    figures: list[Figure] = field(default_factory=list)
    rows: list[dict] = field(default_factory=list)
    facts: dict[str, str] = field(default_factory=dict)


def _absent(run: RunFolder, *stages: str) -> str:
    """Why a section that needs ``stages`` is empty."""
    failed = next((s for s in run.report.stages if s.error), None)
    for stage in stages:
        record = next((s for s in run.report.stages if s.name == stage), None)
        if record is None:
            return f"the {stage} stage did not run" + (f": the {failed.name} stage failed: {failed.error}"
                                                       if failed else "")
        if record.error:
            return f"the {stage} stage failed: {record.error}"
    return f"its files are not in the run's store ({run.report.store_root})"


def _spaced(count: int, most: int) -> list[int]:
    return sorted(set(np.linspace(0, count - 1, min(count, most)).round().astype(int).tolist()))


def _input_section(run: RunFolder, media: MediaFolder) -> Section:
    scene = run.scene
    train = scene.splits["train"] if scene else None
    rgb = run.array(train.rgb) if train and train.rgb else None
    if rgb is None:
        return Section(missing=_absent(run, "ingest"))
    size = display_size(train.height, train.width, min_height=72, max_width=160)
    section = Section(facts={"frames": f"{train.num_frames} train, " + ", ".join(
        f"{s.num_frames} {name}" for name, s in scene.splits.items() if name != "train"),
        "size": f"{train.width}x{train.height} px (factor {scene.factor})", "fps": f"{scene.fps:g}",
        "estimated": ", ".join(f"{k}: {v}" for k, v in scene.estimated.items()) or "nothing (all from the dataset)"})
    if scene.camera_check is not None:
        section.facts["camera check"] = scene.camera_check.summary
    for i in _spaced(train.num_frames, STRIP_FRAMES):
        src = media.png(f"input-{i:04d}.png", for_display(np.asarray(rgb[i]), size))
        section.figures.append(Figure(src, f"t = {train.time_ids[i]} ({train.item_ids[i]})"))
    return section


def _coverage_row(name: str, c) -> dict:
    return {"plan": name, "observed": f"{c.observed_fraction:.1%}", "new": f"{c.new_fraction:.1%}",
            "redundancy": f"{c.redundancy:.2f}", "iou": f"{c.mean_pairwise_iou:.3f}"}


def _omega_fact(pano: PanoramaArtifact) -> str:
    test = "z >= z(P^c) + r" if pano.omega == "depth" else "|p - P^c| >= r"
    radius = "no constraint" if pano.omega_radius_m is None else f"{test}, r = {pano.omega_radius_m:.3f} m"
    relaxed = f"; relaxed: {pano.omega_relaxed}" if pano.omega_relaxed else ""
    return f"{radius}; {pano.omega_frames} frames can start a trajectory{relaxed}"


def _panorama_section(run: RunFolder) -> Section:
    plan = run.manifest("trajectory", TrajectoryArtifact)
    pano = run.manifest("panorama", PanoramaArtifact)
    if plan is None or pano is None:
        return Section(missing=_absent(run, "panorama", "trajectory"))
    section = Section(rows=[_coverage_row(f"{plan.method} (this run)", plan.coverage)]
                      + [_coverage_row(k, v) for k, v in plan.baseline_coverage.items()],
                      facts={"panorama": f"{pano.width_px}x{pano.height_px} px", "up": pano.world_up_source.value,
                             "centre P^c (world, m)": ", ".join(f"{x:.3f}" for x in pano.centre_in_world),
                             "alpha": f"{pano.alpha_deg:g} deg", "search radius R": f"{pano.search_radius_m:.3f} m",
                             "Omega_R": _omega_fact(pano),
                             "observed": f"{pano.stats.observed_fraction:.1%} of the sphere"})
    captions = {"panorama": "Panorama: input footprints, start cameras and trajectories",
                "coverage": "Coverage: frames observing each pixel, and what the trajectories add",
                "top_view": "Top view: input cameras, novel cameras and the centre P^c"}
    for name, caption in captions.items():
        src = run.relative(Path("figures") / f"trajectory-{name}.png")
        if src:
            section.figures.append(Figure(src, caption))
    return section


def _trajectory_section(run: RunFolder, media: MediaFolder) -> Section:
    plan = run.manifest("trajectory", TrajectoryArtifact)
    expanded, refined = run.manifest("expand", ExpandArtifact), run.manifest("prior", PriorArtifact)
    rendered = run.manifest("render", RenderArtifact)
    if plan is None or expanded is None:
        return Section(missing=_absent(run, "trajectory", "expand"))
    fps = run.scene.fps
    section = Section()
    for record, warped in zip(plan.trajectories, expanded.trajectories, strict=True):
        panels, labels = [run.array(warped.rgb)], ["warped"]
        if refined is not None:
            panels.append(run.array(refined.trajectories[record.index].rgb))
            labels.append(f"prior ({refined.backend})")
        video = run.file(rendered.trajectory_videos[record.index]) if rendered is not None else None
        if video is not None:
            panels.append(read_video(video, record.height_px, record.width_px))
            labels.append("rendered 4D scene")
        if any(p is None for p in panels):
            return Section(missing=_absent(run, "expand", "prior"))
        size = display_size(record.height_px, record.width_px, max_width=320)
        frames = side_by_side([np.asarray(p) for p in panels], size)
        src = media.mp4(f"trajectory-{record.index}.mp4", frames, fps)
        direction = ("random" if record.direction_uv is None else
                     "d = (" + ", ".join(f"{x:+.2f}" for x in record.direction_uv) + ")")
        section.rows.append({"index": record.index, "src": src, "labels": labels, "width": frames.shape[2],
                             "height": frames.shape[1],
                             "caption": f"trajectory {record.index}: {direction}, start frame "
                                        f"{record.start_frame if record.start_frame is not None else 'n/a'}, "
                                        f"{len(record.source_frames)} steps, invisible after warping "
                                        f"{np.mean(warped.invisible_fraction):.1%}"})
    return section


def _validation_rows(run: RunFolder, media: MediaFolder, score: SplitScore, scene: SceneArtifact) -> list[dict]:
    truth = scene.splits.get(score.split)
    pred, gt = run.array(score.predictions), run.array(truth.rgb) if truth and truth.rgb else None
    if pred is None or gt is None:
        return []
    size = display_size(score.height, score.width, max_width=320)
    method = slug(score.method)
    rows = []
    for i in _spaced(len(score.frames), VALIDATION_FRAMES):
        frame = score.frames[i]
        error = run.relative(Path("error_maps") / method / score.split / f"{frame.item_id}.png")
        rows.append({"item": frame.item_id, "time": frame.time_id, "camera": frame.camera_id,
                     "render": media.png(f"{score.split}-{method}-{i:04d}-render.png", for_display(pred[i], size)),
                     "truth": media.png(f"{score.split}-{i:04d}-truth.png", for_display(gt[i], size)),
                     "error": error, "height": size[0], "width": size[1],
                     "metrics": [Metric(k, frame.metrics[k], format_metric(frame.metrics[k], k))
                                 for k in metric_order(frame.metrics)]})
    return rows


def _evaluation(run: RunFolder, media: MediaFolder) -> tuple[Section, list[dict], dict]:
    """(validation section, metric tables, protocol facts)."""
    scores = run.manifest("evaluate", EvaluationArtifact)
    scene = run.manifest("estimate", SceneArtifact)
    if scores is None or scene is None:
        return Section(missing=_absent(run, "evaluate")), [], {}
    section = Section(missing=None if scores.splits else "the scene has no evaluation views (no val, beyond or "
                                                         "holdout split with images)")
    for score in scores.splits:
        if score.method in (scores.primary, PASTEL_BACKGROUND):
            section.rows.append({"split": score.split, "method": score.method,
                                 "frames": _validation_rows(run, media, score, scene)})
    tables = []
    for split, rows, columns in split_tables(scores.splits):
        tables.append({"split": split, "columns": [label for label, _ in columns],
                       "caption": f"{split}: {len(rows[0].frames)} frames, {rows[0].width}x{rows[0].height} px"
                                  + (f" ({CAVEAT})" if split == HOLDOUT else ""),
                       "rows": [{"method": s.method, "primary": s.method == scores.primary,
                                 "cells": [Metric(k, s.mean.get(k), format_metric(s.mean.get(k), k))
                                           for _, k in columns]} for s in rows]})
    protocol = {"name": scores.protocol, "description": scores.protocol_description,
                "lpips_unavailable": scores.lpips_unavailable}
    return section, tables, protocol


def _optimisation_section(run: RunFolder) -> Section:
    section = Section()
    for stage in ("fit", "refine"):
        fitted = run.manifest(stage, GaussianSceneArtifact)
        if fitted is None:
            continue
        src = run.relative(Path("figures") / f"{stage}-loss_curve.png")
        if src:
            section.figures.append(Figure(src, f"{stage}: loss terms over {fitted.stats.steps} steps"))
        s = fitted.stats
        row = {"stage": stage, "steps": s.steps, "seconds": f"{s.seconds:.1f}",
               "gaussians": f"{s.num_static} static + {s.num_dynamic} dynamic, K = {s.num_bases}",
               "train PSNR": f"{s.initial_train_psnr:.2f} -> {s.final_train_psnr:.2f} dB"}
        if fitted.refine is not None:
            r = fitted.refine
            row["prior supervises"] = (f"{r.supervised_fraction:.1%} of {r.num_prior_views} views "
                                       f"(invisible {r.invisible_fraction:.1%}, unreliable "
                                       f"{r.unreliable_fraction:.1%})")
        section.rows.append(row)
    if not section.rows:
        section.missing = _absent(run, "fit")
    return section


def _thumbnail(run: RunFolder, media: MediaFolder) -> str | None:
    """``report_files/thumbnail.png`` for the dataset page: the panorama figure, else the first input frame."""
    scene = run.scene
    figure = run.root / "figures" / "trajectory-panorama.png"
    if figure.is_file():
        image = read_png(figure)[..., :3]
    elif scene is not None and scene.splits["train"].rgb is not None and (rgb := run.array(
            scene.splits["train"].rgb)) is not None:
        image = np.asarray(rgb[0])
    else:
        return None
    return media.png("thumbnail.png", for_display(image, display_size(*image.shape[:2], min_height=80,
                                                                         max_width=240)))


def _viewer(run: RunFolder, media: MediaFolder) -> tuple[ViewerData | None, str | None]:
    """The viewer's files, or why there are none. A viewer that cannot be written leaves the rest of the page:
    the section says why, and the log has the traceback."""
    try:
        viewer = write_viewer(run, media)
    except Exception as exc:  # noqa: BLE001 (any failure of the viewer's own code: the page still has the rest)
        log.warning("report of %s: the 4D viewer was not written", run.report.scene, exc_info=exc)
        return None, f"its data could not be written ({type(exc).__name__}: {exc})"
    return viewer, None if viewer else _absent(run, "render")


def write_scene_report(run_dir: Path) -> Path:
    """Write ``run_dir/report.html`` (and ``report_files/``) from the run's artifacts; returns its path."""
    run = load_run(run_dir)
    media = MediaFolder(run.root)
    report = run.report
    validation, tables, protocol = _evaluation(run, media)
    viewer, viewer_missing = _viewer(run, media)
    stages = [{"name": s.name, "status": s.status.value, "seconds": f"{s.seconds:.2f}",
               "compute": f"{s.compute_seconds:.2f}", "queued": f"{s.queued_seconds:.2f}",
               "memory": "" if s.peak_rss_gib is None else f"{s.peak_rss_gib:.2f}",
               "cache": "hit" if s.cache_hit else "", "error": s.error or ""} for s in report.stages]
    context = {
        "title": f"pastel: {report.scene}", "report": report, "stages": stages,
        "headline": [Metric(k, report.metrics[k], format_metric(report.metrics[k], k))
                     for k in metric_order(report.metrics)],
        "input": _input_section(run, media), "panorama": _panorama_section(run),
        "trajectories": _trajectory_section(run, media), "validation": validation, "tables": tables,
        "protocol": protocol, "optimisation": _optimisation_section(run),
        "viewer": viewer, "viewer_missing": viewer_missing,
        "thumbnail": _thumbnail(run, media), "store_missing": run.store is None,
        "params": json.dumps(report.params, indent=2, sort_keys=True),
    }
    return render_page("scene.html.j2", context, run.root / "report.html")
