"""The ``pastel`` command line: thin wrappers that call flows and core functions.

    pastel synth OUT --preset tiny --seed 0     generate a synthetic DyCheck-layout scene
    pastel run SCENE --out OUT                  run reconstruct_scene on one scene
    pastel inspect SCENE_OR_RUN [--json]        print a scene's or a run's validated manifest
    pastel demo                                 generate the demo scene and run it
    pastel eval PRED_DIR SCENE --protocol dycheck [--json]   score a folder of predictions
    pastel bench {synth,panorama,warp,prior,raster} [--json]  benchmarks (JSON on stdout)

Prefect is configured (offline, quiet, embedded server, state under the work
folder) before it is imported. Errors print one line and exit non-zero.
"""

import argparse
import json
import sys
from pathlib import Path

from flows.environment import configure_prefect, work_dir_from_env


def _add_work(p: argparse.ArgumentParser) -> None:
    p.add_argument("--work", type=Path, default=None,
                   help="work folder pastel owns (Prefect home, artifact store); default $PASTEL_HOME or ./.pastel")
    p.add_argument("--store", type=Path, default=None, help="artifact store root; default WORK/store")
    p.add_argument("-v", "--verbose", action="store_true", help="show Prefect's INFO logs")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pastel", description="PASTEL 4D reconstruction pipeline")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("synth", help="generate a synthetic scene in the DyCheck iPhone layout")
    p.add_argument("out", type=Path)
    p.add_argument("--preset", default="tiny", choices=["tiny", "demo", "bench"])
    p.add_argument("--seed", type=int, default=0)

    p = sub.add_parser("run", help="reconstruct one scene")
    p.add_argument("scene", type=Path)
    p.add_argument("--out", type=Path, required=True, help="run folder (report.json, stages/)")
    p.add_argument("--params", type=Path, default=None, help="JSON file with ReconstructParams overrides")
    _add_work(p)

    p = sub.add_parser("inspect", help="print the validated manifest of a scene or a run folder")
    p.add_argument("path", type=Path)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--factor", type=int, default=2, help="image factor for a scene (DyCheck: 2)")

    p = sub.add_parser("demo", help="generate the demo scene and run the whole pipeline on it")
    p.add_argument("--preset", default="demo", choices=["tiny", "demo", "bench"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="run folder; default WORK/runs/<scene>")
    _add_work(p)

    p = sub.add_parser("eval", help="score a folder of predicted images (sorted names) against a scene's views")
    p.add_argument("pred_dir", type=Path)
    p.add_argument("scene", type=Path)
    p.add_argument("--protocol", default="dycheck", choices=["dycheck", "som", "cognvs"])
    p.add_argument("--split", default="val", help="split the predictions are for (default val)")
    p.add_argument("--factor", type=int, default=None, help="image factor (default: the protocol's, else 2)")
    p.add_argument("--lpips-alexnet", type=Path, default=None, help="torchvision alexnet-owt-7be5be79.pth")
    p.add_argument("--lpips-linear", type=Path, default=None, help="LPIPS v0.1 alex.pth")
    p.add_argument("--json", action="store_true", help="print JSON (per-frame and mean); default: the table")
    _add_work(p)

    p = sub.add_parser("bench", help="benchmarks; print JSON")
    p.add_argument("name", choices=["synth", "panorama", "warp", "prior", "raster"])
    p.add_argument("--json", action="store_true", help="print JSON (always on; kept for symmetry)")
    p.add_argument("--presets", nargs="+", default=["tiny", "demo", "bench"], help="synth: presets to time")
    p.add_argument("--scene", type=Path, default=None, help="the scene to run on (default: generated)")
    return parser


def _run_flow(scene: Path, out: Path, args: argparse.Namespace, params_file: Path | None = None) -> int:
    work = work_dir_from_env(args.work)
    configure_prefect(work, verbose=args.verbose)
    from pastel_core.fileio.store import StoreSpec
    from pastel_core.params import ReconstructParams

    params = ReconstructParams()
    if params_file is not None:
        from pastel_core.fileio.dycheck import read_json

        params = ReconstructParams.model_validate(read_json(params_file))
    from flows.reconstruct import reconstruct_scene

    store = StoreSpec(root=(args.store or work / "store").resolve())
    report = reconstruct_scene(scene=scene.resolve(), out=out.resolve(), store=store, params=params)
    for stage in report.stages:
        print(f"  {stage.name:<12} {stage.status.value:<10} {stage.seconds:8.2f} s")
    metrics = out.resolve() / "metrics.md"
    if metrics.exists():
        print("\n" + metrics.read_text())
    print(f"report: {out.resolve() / 'report.json'}")
    return 0


def _inspect(args: argparse.Namespace) -> int:
    from flows.inspect import inspect_path

    payload = inspect_path(args.path, factor=args.factor)
    if args.json:
        print(json.dumps(payload, indent=2, sort_keys=True))
    else:
        for key, value in payload.items():
            print(f"{key}: {json.dumps(value) if not isinstance(value, str) else value}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from pastel_core.evaluate.folder import evaluate_folder
    from pastel_core.evaluate.protocols import get_protocol
    from pastel_core.evaluate.stage import EvaluateConfig
    from pastel_core.fileio.store import ArtifactStore, StoreSpec
    from pastel_core.scenes.ingest import IngestConfig, ingest_scene
    from pastel_core.scenes.source import describe_scene

    work = work_dir_from_env(args.work)
    store = ArtifactStore(StoreSpec(root=(args.store or work / "store").resolve()))
    factor = args.factor or get_protocol(args.protocol).factor or 2
    scene = ingest_scene(describe_scene(args.scene), IngestConfig(factor=factor, require_depth=False), store)
    cfg = EvaluateConfig(protocol=args.protocol, lpips_alexnet=args.lpips_alexnet, lpips_linear=args.lpips_linear)
    result = evaluate_folder(args.pred_dir, scene, args.split, cfg, store)
    print(json.dumps(result, indent=2) if args.json else result["table_markdown"])
    return 0


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "synth":
        from pastel_core.synth.generate import generate_scene

        summary = generate_scene(args.out, args.preset, args.seed)
        print(json.dumps(summary.model_dump(mode="json"), indent=2))
        return 0
    if args.command == "run":
        return _run_flow(args.scene, args.out, args, args.params)
    if args.command == "inspect":
        return _inspect(args)
    if args.command == "demo":
        from pastel_core.synth.generate import generate_scene

        work = work_dir_from_env(args.work)
        scene = work / "scenes" / f"{args.preset}-seed{args.seed}"
        if not scene.exists():
            generate_scene(scene, args.preset, args.seed)
            print(f"generated scene: {scene}")
        out = args.out or work / "runs" / scene.name
        return _run_flow(scene, out, args)
    if args.command == "eval":
        return _eval(args)
    if args.command == "bench":
        if args.name == "panorama":
            from bench.panorama import bench_panorama

            print(json.dumps(bench_panorama(args.scene), indent=2))
            return 0
        if args.name == "raster":
            from bench.raster import bench_raster

            print(json.dumps(bench_raster(), indent=2))
            return 0
        if args.name == "prior":
            from bench.prior import bench_prior

            print(json.dumps(bench_prior([args.scene] if args.scene else None), indent=2))
            return 0
        if args.name == "warp":
            from bench.warp import bench_warp

            print(json.dumps(bench_warp(args.scene), indent=2))
            return 0
        from bench.synth import bench_synth

        print(json.dumps(bench_synth(args.presets), indent=2))
        return 0
    raise AssertionError(args.command)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from pastel_core.errors import PastelError

    try:
        return _dispatch(args)
    except (PastelError, FileExistsError, FileNotFoundError) as exc:
        print(f"pastel: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
