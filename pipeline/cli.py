"""The ``envdream`` command line. Errors are one clear line and a non-zero exit."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

# pipeline.config (yaml, the config models) is imported by the commands that read a config, so
# that `envdream partition` starts as fast as a plain script.
from pipeline.registry import ENTRIES, ConfigError, entry

REPO = Path(__file__).resolve().parent.parent


def default_out(profile: str) -> Path:
    return REPO / "data" / "runs" / profile


def _stage_names(arg: str | None) -> list[str]:
    from stages import OPT_IN

    if not arg:
        return [e.name for e in ENTRIES if e.name not in OPT_IN]
    names = [s.strip() for s in arg.split(",") if s.strip()]
    for n in names:
        entry(n)  # unknown names fail here with the list of stages
    order = [e.name for e in ENTRIES]
    return sorted(names, key=order.index)


def cmd_run(args) -> int:
    from pipeline.config import RunOptions, load_config
    from pipeline.runner import run_pipeline

    config = load_config(args.profile, args.config, args.set or [])
    out = Path(args.out) if args.out else default_out(config.profile)
    options = RunOptions(executor=args.executor, workers=args.workers,
                         ray_address=args.ray_address, progress=not args.no_progress)
    run_pipeline(config, out, _stage_names(args.stages), options)
    print(f"dataset at {out}")
    return 0


def _config_for(out: Path, args):
    from pipeline.config import config_from_dict, load_config

    from schemas.layout import Dataset

    manifest = Dataset(out).manifest_path
    if manifest.exists():
        return config_from_dict(json.loads(manifest.read_text())["config"])
    return load_config(args.profile)


def cmd_status(args) -> int:
    from pipeline.runner import stage_status, verify

    out = Path(args.out)
    if args.verify:
        rows = verify(out)
        for stage, task, rel, why in rows:
            print(f"{stage} {task}: {rel} {why}")
        tasks = len({(stage, task) for stage, task, _, _ in rows})
        print(f"{len(rows)} outputs of {tasks} finished tasks missing or changed; envdream run redoes those tasks"
              if rows else "every finished task's outputs match its marker")
        return 1 if rows else 0
    config = _config_for(out, args)
    rows = stage_status(config, out)
    print(f"{'stage':<15} {'tasks':>11}  state")
    for name, done, total, state in rows:
        print(f"{name:<15} {f'{done}/{total}':>11}  {state}")
    return 0


def cmd_stages(args) -> int:
    for e in ENTRIES:
        cls = e.stage_class()
        print(f"{e.name:<15} reads: {cls.reads}\n{'':<15} writes: {cls.writes}")
    return 0


def cmd_partition(args) -> int:
    from stages.partition.stage import partition_folder

    regions = Path(args.regions) if args.regions else None
    rows = partition_folder(Path(args.connectivity_dir), Path(args.out), regions=regions)
    print(f"partitioned {len(rows)} houses into {args.out}/rooms")
    if regions is not None:
        scored = [r for r in rows if r["purity"] is not None]
        for r in rows:
            print(f"  {r['scan']:<14} " + (f"purity {r['purity']:.3f}  ARI {r['adjusted_rand_index']:.3f}  "
                                         f"({r['rooms']} rooms, {r['regions']} regions)" if r["purity"] is not None
                                         else "no .house regions"))
        if scored:
            print(f"purity against the .house regions: mean {sum(r['purity'] for r in scored) / len(scored):.3f} "
                  f"over {len(scored)} houses ({args.out}/partition_purity.json)")
    return 0


def cmd_world_preview(args) -> int:
    from stages.world.preview import write_previews

    paths = write_previews(Path(args.root), Path(args.out))
    print(f"wrote {len(paths)} contact sheets to {args.out}")
    return 0


def cmd_qa(args) -> int:
    from pipeline.config import RunOptions
    from pipeline.runner import run_pipeline
    from schemas.layout import Dataset

    out = Path(args.out)
    config = _config_for(out, args)
    run_pipeline(config, out, ["qa"], RunOptions(progress=not args.no_progress))
    print(f"report at {Dataset(out).qa_report_path}")
    return 0


def cmd_evaluate(args) -> int:
    from stages.nav.evaluate import evaluate_file
    from stages.nav.metrics import MetricOptions

    options = MetricOptions(spl_reference=args.spl_reference, sdtw_success=args.sdtw_success,
                            collapse_repeats=not args.keep_repeats)
    print(evaluate_file(args.dataset, args.split, args.predictions, args.json, options, args.format))
    if args.json:
        print(f"metrics in {args.json}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="envdream", description="Dream up new houses and instructions for VLN agents.")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run the pipeline (or some stages) into a dataset directory")
    r.add_argument("--profile", default="default", help="profile under data/profiles (tiny, default)")
    r.add_argument("--config", help="a YAML file merged over the profile")
    r.add_argument("--out", help="dataset directory (default data/runs/<profile>)")
    r.add_argument("--stages", help="comma-separated stage names (default: all)")
    r.add_argument("--executor", default="local", choices=["local", "ray"])
    r.add_argument("--workers", type=int, default=0, help="worker processes (default: cores)")
    r.add_argument("--ray-address", help="join this Ray cluster instead of starting a local one")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config key")
    r.add_argument("--no-progress", action="store_true")
    r.set_defaults(fn=cmd_run)

    s = sub.add_parser("status", help="stage-by-stage progress of a dataset directory")
    s.add_argument("--out", required=True)
    s.add_argument("--profile", default="default")
    s.add_argument("--verify", action="store_true",
                   help="hash every finished task's outputs afresh and list those missing or changed")
    s.set_defaults(fn=cmd_status)

    sub.add_parser("stages", help="the stages in order, with what each reads and writes").set_defaults(fn=cmd_stages)

    pa = sub.add_parser("partition", help="partition Matterport3D connectivity graphs into rooms")
    pa.add_argument("connectivity_dir")
    pa.add_argument("--out", required=True)
    pa.add_argument("--regions", metavar="HOUSE_DIR",
                    help="<scan>.house files (a folder of them, or a Matterport3D download): report purity against their regions")
    pa.set_defaults(fn=cmd_partition)

    w = sub.add_parser("world-preview", help="contact sheets (floor plan + panoramas) of a dataset's houses")
    w.add_argument("--root", required=True, help="dataset directory")
    w.add_argument("--out", required=True, help="folder for the PNGs")
    w.set_defaults(fn=cmd_world_preview)

    q = sub.add_parser("qa", help="write qa/report.html and qa/metrics.json for a dataset")
    q.add_argument("--out", required=True)
    q.add_argument("--profile", default="default")
    q.add_argument("--no-progress", action="store_true")
    q.set_defaults(fn=cmd_qa)

    ev = sub.add_parser("evaluate", help="score an R2R prediction file (TL, NE, SR, OSR, SPL, nDTW, sDTW, CLS)")
    ev.add_argument("--dataset", required=True, help="dataset directory (connectivity/ and annotations/R2R_<split>.json)")
    ev.add_argument("--split", required=True, help="annotations/R2R_<split>.json, e.g. heldout or val_unseen")
    ev.add_argument("--predictions", required=True, help='JSON list of {"instr_id", "trajectory"} (R2R leaderboard format)')
    ev.add_argument("--json", help="also write the metrics here")
    ev.add_argument("--format", default="auto", choices=["auto", "r2r", "duet"], help="trajectory entries")
    ev.add_argument("--spl-reference", default="shortest", choices=["shortest", "path"],
                    help="SPL's reference length: shortest start-goal distance (EnvDrop) or the gold path's (DUET)")
    ev.add_argument("--sdtw-success", default="sr", choices=["sr", "le"],
                    help="sDTW success: NE < 3 m (DUET) or NE <= 3 m (google r4r)")
    ev.add_argument("--keep-repeats", action="store_true", help="score consecutive repeated viewpoints as given")
    ev.set_defaults(fn=cmd_evaluate)
    return p


def main(argv: list[str] | None = None) -> int:
    from pipeline.lock import DatasetLocked
    from pipeline.runner import DiskFull
    from pipeline.stage import CheckFailed
    from schemas.errors import DataError

    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except (DataError, ConfigError, DatasetLocked, DiskFull) as exc:  # bad input: one line; anything else is a bug, with its traceback
        if args.debug:
            raise
        cause = getattr(exc, "cause", None)  # Ray wraps task errors
        msg = str(cause or exc).strip()
        print(f"envdream: error: {msg}", file=sys.stderr)
        return 2
    except CheckFailed as exc:
        print(f"envdream: check failed: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # a full disk outside a task (the manifest, a marker): one line too
        import errno

        from pipeline.runner import disk_full

        if exc.errno != errno.ENOSPC or args.debug:
            raise
        where = Path(exc.filename) if exc.filename else Path(getattr(args, "out", None) or ".")
        print(f"envdream: error: {disk_full(where)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("envdream: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
