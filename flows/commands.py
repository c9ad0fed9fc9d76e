"""What each ``pastel`` sub-command does (the parser is ``flows/cli.py``)."""

import argparse
import contextlib
import json
import logging
import sys
from collections.abc import Iterator
from pathlib import Path

from flows.console import log_file_path, print_table, progress_bars, route_logs, stderr
from flows.environment import configure_prefect, shared_server, work_dir_from_env

_log_path: Path | None = None


class SceneFailed(Exception):
    """A scene's reconstruction failed on its data or in a stage (exit 1); the error is ``__cause__``."""


@contextlib.contextmanager
def _scene_failures() -> Iterator[None]:
    """Errors of the scene's data or of a stage (pastel's typed errors, but not configuration ones, and the
    operating system's) as ``SceneFailed``; anything else is left as it is (an internal error)."""
    from pastel_core.errors import ConfigError, PastelError

    try:
        yield
    except ConfigError:
        raise
    except (PastelError, OSError) as exc:
        raise SceneFailed(str(exc)) from exc


def current_log_path() -> Path | None:
    """The log file of this command (None before Prefect is set up)."""
    return _log_path


def _setup(args: argparse.Namespace, command: str) -> tuple[Path, "StoreSpec"]:  # noqa: F821
    """Prefect configured and imported, logs routed; returns (work folder, store)."""
    global _log_path
    work = work_dir_from_env(args.work)
    configure_prefect(work, verbose=args.verbose or args.debug)
    import prefect  # noqa: F401  (configures logging)

    from pastel_core.fileio.store import StoreSpec

    _log_path = log_file_path(work, command)
    level = logging.DEBUG if args.debug else logging.INFO if args.verbose else logging.CRITICAL
    route_logs(_log_path, level)
    return work, StoreSpec(root=(args.store or work / "store").resolve(), results_url=args.results_url)


def _params(args: argparse.Namespace):
    from pastel_core.jobs.presets import preset_params
    from pastel_core.params import load_params

    return load_params(args.config, tuple(args.assignments), base=preset_params(args.preset))


def _job(args: argparse.Namespace):
    from pastel_core.jobs.dataset import DatasetJobConfig

    return DatasetJobConfig(scenes_at_once=args.scenes_at_once, heavy_at_once=args.heavy_at_once,
                            heavy_limit=args.heavy_limit, only=tuple(args.only), workers=args.workers,
                            runner=args.runner or ("process" if args.workers else "thread"),
                            dask_address=args.dask_address, ray_address=args.ray_address,
                            until=getattr(args, "until", None))  # nightly has none: it scores every stage


def _progress(args: argparse.Namespace):
    return progress_bars(enabled=not args.no_progress and stderr.is_terminal)


def _print_report(report, out: Path) -> None:
    rows = [{"stage": s.name, "status": s.status.value, "seconds": f"{s.seconds:.2f}", "error": s.error or ""}
            for s in report.stages]
    print_table(f"{report.scene}: {report.status} in {report.seconds:.1f} s", rows)
    if (out / "metrics.md").exists():
        print("\n" + (out / "metrics.md").read_text())
    print(f"report: {out / 'report.json'}")
    if (out / "report.html").is_file():
        print(f"report: {out / 'report.html'}")
    from pastel_core.report.viewer import has_viewer

    if has_viewer(out):
        print(f"4D viewer: pastel view {out}  (or open {(out / 'report.html').resolve().as_uri()}#viewer)")
    if report.camera_check is not None and not report.camera_check.trusted:
        print(f"pastel: scene {report.scene}: cameras {report.camera_check.summary}", file=sys.stderr)


def _run_scene(args: argparse.Namespace, scene: Path, out: Path) -> int:
    from pastel_core.artifacts.models import SceneKind
    from pastel_core.errors import ConfigError
    from pastel_core.scenes.casual import probe_video
    from pastel_core.scenes.source import detect_kind, require_text_path

    if not scene.exists():
        raise ConfigError(f"{scene.resolve()}: no such scene folder or video file")
    # before Prefect starts: run names and reports are JSON text, and a scene pastel cannot read is one line
    with _scene_failures():
        require_text_path(scene.resolve())
        if detect_kind(scene.resolve()) is SceneKind.VIDEO:
            probe_video(scene.resolve())
    work, store = _setup(args, "run")  # sets Numba's cache folder, which the stages' configs import
    params = _params(args)  # the whole ReconstructParams, validated before any stage runs
    from flows.reconstruct import reconstruct_scene

    with shared_server(), _progress(args), _scene_failures():
        report = reconstruct_scene(scene=scene.resolve(), out=out.resolve(), store=store, params=params,
                                   until=args.until)
    if args.json:
        print(json.dumps(report.model_dump(mode="json"), indent=2, sort_keys=True))
    else:
        _print_report(report, out.resolve())
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    return _run_scene(args, args.scene, args.out)


def cmd_demo(args: argparse.Namespace) -> int:
    from pastel_core.synth.generate import generate_scene

    work = work_dir_from_env(args.work)
    shape = "" if args.scene_shape == "arc" else f"-{args.scene_shape}"
    scene = work / "scenes" / f"{args.scene_preset}{shape}-seed{args.seed}"
    if not scene.exists():
        generate_scene(scene, args.scene_preset, args.seed, shape=args.scene_shape)
        print(f"generated scene: {scene}")
    return _run_scene(args, scene, args.out or work / "runs" / scene.name)


def cmd_dataset(args: argparse.Namespace) -> int:
    work, store = _setup(args, "dataset")
    params, job = _params(args), _job(args)
    from flows.dataset import reconstruct_dataset
    from pastel_core.jobs.dataset import summary_rows

    with shared_server(), _progress(args):
        summary = reconstruct_dataset(root=args.root.resolve(), out=args.out.resolve(), store=store,
                                      params=params, job=job)
    if args.json:
        print(json.dumps(summary.model_dump(mode="json"), indent=2, sort_keys=True))
    else:
        print_table(f"{summary.root}: {len(summary.scenes) - len(summary.failed)}/{len(summary.scenes)} "
                    f"completed in {summary.seconds:.0f} s", summary_rows(summary))
        print(f"summary: {args.out.resolve() / 'summary.md'}")
        if (args.out.resolve() / "report.html").is_file():
            print(f"report: {args.out.resolve() / 'report.html'}")
    for o in summary.failed:
        print(f"pastel: scene {o.scene} failed: {o.failed_stage + ': ' if o.failed_stage else ''}{o.error} "
              f"(log: {_log_path})", file=sys.stderr)
    return 1 if summary.failed else 0


def cmd_nightly(args: argparse.Namespace) -> int:
    work, store = _setup(args, "nightly")
    from pastel_core.params import parse_assignment

    tolerance = {k: float(v) for k, v in map(parse_assignment, args.tolerance)}
    job = _job(args)
    from flows.benchmark import benchmark

    with shared_server(), _progress(args):
        record = benchmark(root=args.root.resolve(), out=args.out.resolve(), store=store, dataset=args.dataset,
                           preset=args.preset, history=args.history.resolve() if args.history else None,
                           tolerance=tolerance, job=job)
    if args.json:
        print(json.dumps(record.model_dump(mode="json"), indent=2, sort_keys=True))
    else:
        print((args.out.resolve() / "benchmark.md").read_text())
        if (args.out.resolve() / "report.html").is_file():
            print(f"report: {args.out.resolve() / 'report.html'}")
    if record.summary.failed:
        return 1
    return 3 if record.regressions else 0


def cmd_ablate(args: argparse.Namespace) -> int:
    work, store = _setup(args, "ablate")
    from pastel_core.jobs.ablation import ABLATE_GROUPS

    params = _params(args)
    from flows.ablate import ablate

    with shared_server(), _progress(args):
        table = ablate(scene=args.scene.resolve(), out=args.out.resolve(), store=store, params=params,
                       groups=tuple(args.groups or ABLATE_GROUPS))
    print((args.out.resolve() / "ablation.md").read_text())
    return 1 if any(r.status.value == "failed" for r in table.rows) else 0


def cmd_synth(args: argparse.Namespace) -> int:
    import shutil
    import tempfile

    from pastel_core.synth.export import export_scene
    from pastel_core.synth.generate import generate_scene

    if args.layout == "dycheck":
        summary = generate_scene(args.out, args.preset, args.seed, shape=args.shape)
    else:
        with tempfile.TemporaryDirectory(dir=Path(args.out).resolve().parent, prefix=".synth-") as tmp:
            summary = generate_scene(Path(tmp) / "dycheck", args.preset, args.seed, shape=args.shape)
            export_scene(Path(tmp) / "dycheck", args.out, args.layout)
            shutil.rmtree(Path(tmp) / "dycheck")
        summary = summary.model_copy(update={"out_dir": Path(args.out)})
    print(json.dumps({**summary.model_dump(mode="json"), "layout": args.layout}, indent=2))
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    from flows.inspect import inspect_path

    payload = inspect_path(args.path, factor=args.factor)
    if args.json:
        print(json.dumps(payload, indent=2, sort_keys=True))
    else:
        for key, value in payload.items():
            print(f"{key}: {json.dumps(value) if not isinstance(value, str) else value}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Rebuild report.html from what a run or a dataset job wrote (nothing is recomputed)."""
    from pastel_core.artifacts.jobs import DatasetSummary
    from pastel_core.errors import ArtifactError
    from pastel_core.fileio.dycheck import read_model
    from pastel_core.report.dataset import write_dataset_report
    from pastel_core.report.scene import write_scene_report

    folder = args.path.resolve()
    if (folder / "summary.json").is_file():
        summary = read_model(folder / "summary.json", DatasetSummary)
        for o in summary.scenes:
            if (Path(o.run_dir) / "report.json").is_file():
                print(f"report: {write_scene_report(Path(o.run_dir))}")
        print(f"report: {write_dataset_report(folder, summary)}")
    elif (folder / "report.json").is_file():
        print(f"report: {write_scene_report(folder)}")
    else:
        raise ArtifactError(folder, "holds neither report.json (a run folder) nor summary.json (a dataset job)")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    """Open a run's 4D viewer (its report.html) in the default browser; nothing is recomputed."""
    import webbrowser

    from pastel_core.errors import ArtifactError
    from pastel_core.report.viewer import has_viewer

    folder = args.path.resolve()
    page = folder / "report.html"
    if not page.is_file():
        raise ArtifactError(page, "is missing: `pastel report RUN` writes it from the run's artifacts")
    if not has_viewer(folder):
        raise ArtifactError(page, "has no 4D viewer: the run did not complete its render stage, or the page "
                                  "predates the viewer (`pastel report RUN` writes it again)")
    url = f"{page.as_uri()}#viewer"
    print(f"viewer: {url}")
    if not args.print_only and not webbrowser.open(url):
        print("pastel: no browser found here: open the URL above on a machine that has one", file=sys.stderr)
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from pastel_core.evaluate.folder import evaluate_folder
    from pastel_core.evaluate.protocols import get_protocol
    from pastel_core.evaluate.stage import EvaluateConfig
    from pastel_core.fileio.store import ArtifactStore, StoreSpec
    from pastel_core.scenes.source import describe_scene
    from pastel_core.scenes.stage import IngestConfig, ingest_stage

    work = work_dir_from_env(args.work)
    store = ArtifactStore(StoreSpec(root=(args.store or work / "store").resolve()))
    factor = args.factor or get_protocol(args.protocol).factor or 2
    scene = ingest_stage(describe_scene(args.scene), IngestConfig(factor=factor, require_depth=False), store)
    cfg = EvaluateConfig(protocol=args.protocol, lpips_alexnet=args.lpips_alexnet, lpips_linear=args.lpips_linear)
    result = evaluate_folder(args.pred_dir, scene, args.split, cfg, store)
    print(json.dumps(result, indent=2) if args.json else result["table_markdown"])
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from pastel_core.exports.folder import export_run

    written = export_run(args.run, args.to, args.store)
    if args.json:
        print(json.dumps({"to": str(Path(args.to).resolve()), "exports": written}, indent=2))
    else:
        for kind, path in written.items():
            print(f"{kind}: {Path(args.to) / path}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from flows.benches import BENCHES

    print(json.dumps(BENCHES[args.name](args), indent=2))
    return 0


COMMANDS = {"run": cmd_run, "demo": cmd_demo, "dataset": cmd_dataset, "nightly": cmd_nightly,
            "ablate": cmd_ablate, "synth": cmd_synth, "inspect": cmd_inspect, "report": cmd_report,
            "eval": cmd_eval, "export": cmd_export, "bench": cmd_bench, "view": cmd_view}
