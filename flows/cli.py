"""The ``pastel`` command line: thin wrappers that call flows and core functions.

    pastel demo                                  generate the demo scene and run it
    pastel run SCENE --out OUT                   reconstruct one scene
    pastel dataset ROOT --out OUT                every scene of a dataset (exit 1 if any failed)
    pastel nightly ROOT --out OUT --dataset dycheck --preset default     nightly benchmark (exit 3 on regression)
    pastel ablate SCENE --out OUT [--groups components epsilon ...]     the paper's ablation tables
    pastel eval PRED_DIR SCENE --protocol dycheck [--json]               score a folder of predictions
    pastel export RUN --to DIR [--store STORE]   a finished run's exports (PLY, scene4d.npz, DyCheck renders, ...)
    pastel synth OUT --preset tiny --seed 0      generate a synthetic scene (--shape room, --layout video...)
    pastel inspect SCENE_OR_RUN [--json]         print a scene's or a run's validated manifest
    pastel report RUN_OR_JOB                     rebuild report.html from a run's or a dataset job's artifacts
    pastel bench {synth,panorama,coverage,readings,gaussians,warp,prior,raster,pipeline,scale,gpu,estimate,reliability}
                                                 benchmarks (JSON)

Parameters: ``--config FILE`` (JSON, TOML or YAML, nested like ReconstructParams), then ``--set key=value``
(repeatable; ``pastel run --help`` lists every key). Prefect is configured (offline, quiet, embedded
server, state under the work folder) before it is imported. Errors print one line and the log file's
path, with the traceback only under ``--debug``. ``pastel benchmark``, the old name of ``pastel nightly``, still
works and says so on stderr.
"""

import argparse
import sys
from pathlib import Path

from flows.benches import BENCHES

SHAPES = ("arc", "room", "tabletop", "orbit")
#: Old command names, still accepted: each prints one deprecation line, then runs its new name.
RENAMED = {"benchmark": "nightly"}

#: Exit codes (``pastel --help``, README "Commands"; tests/flows/test_exit_codes.py).
EXIT_OK, EXIT_SCENE_FAILED, EXIT_USAGE, EXIT_REGRESSION, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
EXIT_CODES = """exit codes:
  0    success
  1    a scene failed (pastel run, demo, dataset, nightly, ablate): its data or a stage, named on stderr
  2    a usage or configuration error, found before any work started (bad option, key, value or path)
  3    pastel nightly: a benchmark regression against the previous night or the paper
  4    an internal error of pastel (a bug: please report it with the log file stderr names)
  130  interrupted (completed stages are cached: run the same command again to resume)"""


def _params_epilog() -> str:
    from pastel_core.params import describe_fields

    rows = describe_fields()
    width = max(len(k) + len(d) for k, d, _ in rows) + 3
    lines = ["parameters (--set KEY=VALUE, or nested in --config FILE):"]
    lines += [f"  {f'{k}={d}':<{width}} {desc}" for k, d, desc in rows]
    return "\n".join(lines)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--work", type=Path, default=None, help="work folder pastel owns (Prefect home, artifact "
                                                            "store, logs); default $PASTEL_HOME or ./.pastel")
    p.add_argument("--store", type=Path, default=None, help="artifact store root; default WORK/store")
    p.add_argument("--results-url", default=None, metavar="URL",
                   help="fsspec location (s3://bucket/prefix) for Prefect's results and cache records, shared by "
                        "workers on other machines; default: under the store")
    p.add_argument("-v", "--verbose", action="store_true", help="show Prefect's INFO logs on the terminal")
    p.add_argument("--debug", action="store_true", help="show every log and the traceback of an error")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (logs still go to the log file)")


def _add_params(p: argparse.ArgumentParser, preset: bool = True) -> None:
    p.add_argument("--config", type=Path, default=None, help="JSON/TOML/YAML file of parameter overrides")
    p.add_argument("--set", dest="assignments", action="append", default=[], metavar="KEY=VALUE",
                   help="override one parameter (repeatable), e.g. --set refine.unreliable_ssim=0.1")
    if preset:
        p.add_argument("--preset", default="default", help="named preset applied first: default, paper, smoke")


def _add_json(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--json", action="store_true", help=f"print {what} as JSON on stdout (logs and progress stay "
                                                       "on stderr)")


def _add_until(p: argparse.ArgumentParser) -> None:
    from pastel_core.stages import STAGES

    p.add_argument("--until", default=None, choices=list(STAGES), metavar="STAGE",
                   help="run the stages up to STAGE and stop, with the report of those stages (estimate: the "
                        f"cameras only, in OUT/exports/); one of {', '.join(STAGES)}")


def _add_job(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenes-at-once", type=int, default=2, help="scenes running at the same time (default 2)")
    p.add_argument("--heavy-at-once", type=int, default=None,
                   help="slots of the heavy-stage limit (prior, fit, refine, render at once over all scenes and "
                        "jobs): one per GPU (default: the limit's size, 1 when new)")
    p.add_argument("--heavy-limit", default="pastel-heavy",
                   help="the Prefect global concurrency limit the heavy stages share with every pastel job of the "
                        "same server (default pastel-heavy)")
    p.add_argument("--only", nargs="+", default=[], metavar="SCENE", help="run only these scene names")
    p.add_argument("--runner", default=None, choices=["thread", "process", "dask", "ray"],
                   help="where scenes run (default: threads, or processes with --workers); dask and ray need the "
                        "extras of the same name")
    p.add_argument("--workers", type=int, default=0,
                   help="worker processes of the process pool or of a local Dask / Ray cluster; they share one "
                        "local Prefect server (default: threads)")
    p.add_argument("--dask-address", default=None, help="an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster: auto or ray://head:10001")


def _parser(with_params_help: bool = True) -> argparse.ArgumentParser:
    """``with_params_help``: list every parameter in the help (imports every stage's config, and so Numba,
    whose cache folder must be set first: only when help is asked for)."""
    import pastel_core

    parser = argparse.ArgumentParser(prog="pastel", description="PASTEL 4D reconstruction pipeline",
                                     epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"pastel {pastel_core.__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    fmt = argparse.RawDescriptionHelpFormatter
    epilog = _params_epilog() if with_params_help else None

    p = sub.add_parser("demo", help="generate the demo scene and run the whole pipeline on it",
                       epilog=epilog, formatter_class=fmt)
    p.add_argument("--scene-preset", default="demo", choices=["tiny", "demo", "bench"], help="synthetic scene size")
    p.add_argument("--scene-shape", default="arc", choices=SHAPES,
                   help="synthetic scene shape: arc (default), room, tabletop, orbit")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="run folder; default WORK/runs/<scene>")
    _add_common(p)
    _add_params(p)
    _add_until(p)
    _add_json(p, "the run report (report.json)")

    p = sub.add_parser("run", help="reconstruct one scene", epilog=epilog, formatter_class=fmt)
    p.add_argument("scene", type=Path)
    p.add_argument("--out", type=Path, required=True, help="run folder (report.json, stages/, metrics.md, "
                                                           "exports/)")
    _add_common(p)
    _add_params(p)
    _add_until(p)
    _add_json(p, "the run report (report.json)")

    p = sub.add_parser("dataset", help="reconstruct every scene of a dataset root", epilog=epilog,
                       formatter_class=fmt)
    p.add_argument("root", type=Path, help="a folder of scene folders (or one scene)")
    p.add_argument("--out", type=Path, required=True, help="job folder: OUT/<scene>/ and OUT/summary.{json,md}")
    _add_common(p)
    _add_params(p)
    _add_job(p)
    _add_until(p)
    _add_json(p, "the job's summary (summary.json)")

    p = sub.add_parser("nightly", help="nightly benchmark: a dataset with a fixed preset, compared with the "
                                       "previous night and the paper (formerly pastel benchmark)")
    p.add_argument("root", type=Path)
    p.add_argument("--out", type=Path, required=True, help="benchmark folder (runs/, benchmark.md, history/)")
    p.add_argument("--dataset", default="dycheck", choices=["dycheck", "kubric4d", "nsff", "synthetic"])
    p.add_argument("--preset", default="default", help="fixed preset: default, paper, smoke")
    p.add_argument("--history", type=Path, default=None, help="folder of past records; default OUT/history")
    p.add_argument("--tolerance", action="append", default=[], metavar="METRIC=VALUE",
                   help="allowed worsening before a regression, e.g. psnr=0.3 (repeatable)")
    _add_common(p)
    _add_job(p)
    _add_json(p, "the night's record (as written to history/)")

    p = sub.add_parser("ablate", help="the paper's ablation tables on one scene", epilog=epilog,
                       formatter_class=fmt)
    p.add_argument("scene", type=Path)
    p.add_argument("--out", type=Path, required=True, help="ablation folder: one run per variant, ablation.md")
    p.add_argument("--groups", nargs="+", default=None,
                   help="tables to make: components M L epsilon 'depth noise' 'pose noise' readings (default: these; "
                        "also 4d and steps, which pastel bench gaussians runs)")
    _add_common(p)
    _add_params(p)

    p = sub.add_parser("synth", help="generate a synthetic scene (DyCheck iPhone layout, or another one)")
    p.add_argument("out", type=Path, help="scene folder (a video file for --layout video)")
    p.add_argument("--preset", default="tiny", choices=["tiny", "demo", "bench"])
    p.add_argument("--layout", default="dycheck", choices=["dycheck", "kubric4d", "nsff", "video", "images"],
                   help="write the scene in this dataset layout (default: DyCheck iPhone)")
    p.add_argument("--shape", default="arc", choices=SHAPES,
                   help="arc: a handheld arc in a large room (default); room: inside a room near one wall; "
                        "tabletop: objects on a table against a wall; orbit: the camera orbits the objects")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")

    p = sub.add_parser("inspect", help="print the validated manifest of a scene or a run folder")
    p.add_argument("path", type=Path)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--factor", type=int, default=2, help="image factor for a scene (DyCheck: 2)")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")

    p = sub.add_parser("report", help="rebuild report.html of a run folder or a dataset job from its artifacts")
    p.add_argument("path", type=Path, help="run folder (report.json) or dataset job folder (summary.json)")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")

    p = sub.add_parser("view", help="open a run's 4D viewer (the interactive section of its report.html) in a browser")
    p.add_argument("path", type=Path, help="run folder (report.html)")
    p.add_argument("--print", dest="print_only", action="store_true", help="print the page's URL, open nothing")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")

    p = sub.add_parser("eval", help="score a folder of predicted images (sorted names) against a scene's views")
    p.add_argument("pred_dir", type=Path)
    p.add_argument("scene", type=Path)
    p.add_argument("--protocol", default="dycheck", choices=["dycheck", "som", "kubric4d", "cognvs", "nvidia"])
    p.add_argument("--split", default="val", help="split the predictions are for (default val)")
    p.add_argument("--factor", type=int, default=None, help="image factor (default: the protocol's, else 2)")
    p.add_argument("--lpips-alexnet", type=Path, default=None, help="torchvision alexnet-owt-7be5be79.pth")
    p.add_argument("--lpips-linear", type=Path, default=None, help="LPIPS v0.1 alex.pth")
    p.add_argument("--json", action="store_true", help="print JSON (per-frame and mean); default: the table")
    _add_common(p)

    p = sub.add_parser("export", help="write a finished run's exports again: cameras, splat.ply, scene4d.npz, "
                                      "renders in DyCheck's layout, videos")
    p.add_argument("run", type=Path, help="run folder (report.json)")
    p.add_argument("--to", type=Path, required=True, help="folder to write (created; files there are replaced)")
    p.add_argument("--store", type=Path, default=None, help="the run's artifact store, where it is no longer at "
                                                            "the path report.json names")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")

    p = sub.add_parser("bench", help="micro-benchmarks (speed, memory, coverage, readings, crash recovery); print "
                                     "JSON (the nightly dataset benchmark is pastel nightly)")
    p.add_argument("name", choices=list(BENCHES))
    p.add_argument("--json", action="store_true", help="print JSON (always on; kept for symmetry)")
    p.add_argument("--presets", nargs="+", default=None, help="synth: presets to time (default: tiny demo bench); "
                                                              "coverage: presets measured (default: tiny demo); scale: "
                                                              "the parameter preset (default: default)")
    p.add_argument("--seeds", type=int, default=5, help="coverage: seeds 0..N-1 of each preset; readings, gaussians: "
                                                        "of the arc shape (default 5)")
    p.add_argument("--shapes", nargs="*", default=None, choices=SHAPES[1:],
                   help="readings, gaussians: the other scene shapes (default: room tabletop orbit; none: arc only)")
    p.add_argument("--shape-seeds", type=int, default=1, help="readings, gaussians: seeds 0..N-1 of each other shape "
                                                              "(default 1)")
    p.add_argument("--groups", nargs="+", default=None, help="gaussians: the ablation groups run (default: 4d; "
                                                             "steps: the fit's step count)")
    p.add_argument("--scene", type=Path, default=None, help="the scene to run on (default: generated)")
    p.add_argument("--work", type=Path, default=None, help="pipeline, reliability, scale, gpu: work folder "
                                                           "(default: a temporary one); scale rewrites "
                                                           "WORK/scale.json after each setting")
    p.add_argument("--trials", type=int, default=3, help="reliability: kills per stage (default 3)")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    return parser


def parse_args(argv: list[str]) -> argparse.Namespace:
    """``argv`` parsed; an old command name (``RENAMED``) is read as its new one, after one line on stderr."""
    if argv and argv[0] in RENAMED:
        print(f"pastel {argv[0]} is deprecated: use pastel {RENAMED[argv[0]]}", file=sys.stderr)
        argv = [RENAMED[argv[0]], *argv[1:]]
    return _parser(with_params_help=any(a in ("-h", "--help") for a in argv)).parse_args(argv)


def _error_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else ""


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from flows.commands import COMMANDS, SceneFailed

    try:
        return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print("pastel: interrupted; completed stages are cached: run the same command again to resume",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if getattr(args, "debug", False):
            raise
        from flows.commands import current_log_path
        from pastel_core.errors import PastelError

        log_path = current_log_path()
        if log_path:
            import logging

            logging.getLogger("pastel.cli").error("pastel %s failed", args.command, exc_info=exc)
        where = f" (log: {log_path})" if log_path else " (run with --debug for the traceback)"
        cause = exc.__cause__ if isinstance(exc, SceneFailed) and exc.__cause__ is not None else exc
        if isinstance(exc, SceneFailed):
            code, kind = EXIT_SCENE_FAILED, ""
        elif isinstance(exc, PastelError | OSError):  # what the user gave: a bad option, value or path
            code, kind = EXIT_USAGE, ""
        else:
            code, kind = EXIT_INTERNAL, f"internal error: {type(cause).__name__}: "
        print(f"pastel: error: {kind}{_error_line(cause)}{where}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
