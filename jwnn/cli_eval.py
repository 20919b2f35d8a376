"""``jwnn eval``: run trackers over clips with one set of metrics, batched and sharded for DRASiW.

    jwnn eval --clips DIR --trackers drasiw,MIL,KCF --out OUT [--config JSON | key=value ...]
              [--sweep n=6,8 radius=8,10 ...] [--batch/--no-batch] [--grid exact|median|HxW]
    jwnn eval --list

Writes OUT/results/<tracker>/<clip>.{txt,json} as each clip finishes (a rerun resumes), then
OUT/report.json, OUT/report.md and OUT/plots/ (and OUT/sweep.{json,md} with --sweep). Trackers that
are not installed here are skipped with the reason. Several hosts: ``--coordinator HOST:PORT
--num-processes N --process-id I`` on each; the clips are split by process index and process 0
writes the report once all have finished.

``add_eval_parser(subparsers)`` / ``run_eval(args)`` plug into ``jwnn.cli``; ``python -m
jwnn.cli_eval ...`` runs it alone.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _config(items):
    """``--config``: one JSON object, a .json file, or key=value pairs (values parsed as JSON);
    None without items (each DRASiW tracker name then runs its own preset)."""
    from jwnn.track import TrackerConfig

    if not items:
        return None
    if len(items) == 1 and items[0].lstrip().startswith("{"):
        return TrackerConfig.from_dict(json.loads(items[0]))
    if len(items) == 1 and items[0].endswith(".json") and "=" not in items[0]:
        return TrackerConfig.from_dict(json.loads(Path(items[0]).read_text()))
    d: dict = {}
    for it in items:
        if "=" not in it:
            raise ValueError(f"--config takes JSON or key=value pairs; got {it!r}")
        k, v = it.split("=", 1)
        try:
            val = json.loads(v)
        except json.JSONDecodeError:
            val = v
        if k.startswith("filter_params."):
            d.setdefault("filter_params", {})[k.split(".", 1)[1]] = val
        else:
            d[k] = val
    return TrackerConfig.from_dict(d)


def _grid(text: str):
    if text in ("exact", "median"):
        return text
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--grid is exact, median or HxW (e.g. 40x40); got {text!r}") from None
    return (h, w)


def resolve_clips(paths) -> list[Path]:
    """Clip folders from ``--clips``: a folder of clips (``list_clips``) or clip paths themselves."""
    from jwnn.clips import list_clips

    out = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise FileNotFoundError(f"--clips: {p} does not exist")
        found = list_clips(p) if p.is_dir() else []
        out.extend(found if found else [p])
    return out


def add_eval_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``eval`` sub-command to an argparse ``subparsers`` object; returns its parser."""
    p = subparsers.add_parser("eval", help="evaluate trackers on clips (metrics, plots, sweeps)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--clips", nargs="+", help="a folder of clips, or clip folders / videos")
    p.add_argument("--trackers", default="drasiw,MIL", help="comma-separated names (see --list)")
    p.add_argument("--config", nargs="+", default=None, metavar="JSON|key=value",
                   help="DRASiW settings: a JSON object, a .json file or key=value pairs")
    p.add_argument("--sweep", nargs="+", default=None, metavar="key=v1,v2",
                   help="also sweep DRASiW settings over this grid in one batched run")
    p.add_argument("--criterion", default="auc", choices=("auc", "precision20", "sr"),
                   help="what the sweep's best setting maximises")
    p.add_argument("--out", help="output folder")
    p.add_argument("--batch", action=argparse.BooleanOptionalAction, default=True,
                   help="run DRASiW batched over clips (vmapped, sharded over devices)")
    p.add_argument("--grid", default="exact", help="batch retina grid: exact (per clip), median, or HxW")
    p.add_argument("--resume", action=argparse.BooleanOptionalAction, default=True,
                   help="skip clips already complete in --out")
    p.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("--seed", type=int, default=0, help="seed of every tracker")
    p.add_argument("--list", action="store_true", help="list the trackers and whether they can run here")
    p.add_argument("--coordinator", default=None, help="host:port of process 0 (several processes)")
    p.add_argument("--num-processes", type=int, default=None)
    p.add_argument("--process-id", type=int, default=None)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run_eval)
    return p


def run_eval(args) -> int:
    """Run ``jwnn eval`` from parsed arguments; returns the exit status."""
    from jwnn.evaluate import batch, registry, report, runner, sweep

    if args.list:
        print(registry.describe())
        return 0
    if not args.clips or not args.out:
        print("jwnn eval: --clips and --out are required (or --list)", file=sys.stderr)
        return 2
    try:
        from jwnn.track import TrackerConfig

        config = _config(args.config).replace(seed=args.seed) if args.config else None
        grid = _grid(args.grid)
        clips = resolve_clips(args.clips)
        names = [n.strip() for n in args.trackers.split(",") if n.strip()]
        specs = [registry.get(n) for n in names]
        grid_spec = sweep.parse_grid(args.sweep, config or TrackerConfig()) if args.sweep else None
    except (ValueError, TypeError, FileNotFoundError) as e:
        print(f"jwnn eval: {e}", file=sys.stderr)
        return 2
    distributed = bool(args.num_processes and args.num_processes > 1)
    if distributed:
        batch.initialize(args.coordinator, args.num_processes, args.process_id)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.quiet
    ran = []
    for spec in specs:
        why = spec.missing()
        if why is not None:
            print(f"jwnn eval: skipping {spec.name}: {why}", file=sys.stderr)
            continue
        ran.append(spec.name)
        preset = spec.factory(seed=args.seed).config if spec.family == "drasiw" else None  # drasiw or drasiw-paper
        if spec.jax and args.batch:
            batch.evaluate_batch(out, clips, config or preset, name=spec.name, grid=grid, resume=args.resume,
                                 progress=progress, distributed=distributed)
        else:
            mine = batch.process_share(clips) if distributed else clips
            cfg = (config or preset) if spec.family == "drasiw" else None
            runner.run([spec.name], mine, out, config=cfg, seed=args.seed, resume=args.resume, progress=progress)
    best = None
    if grid_spec:
        best = sweep.run_sweep(out, clips, config or TrackerConfig(), grid_spec, grid_mode=grid, criterion=args.criterion,
                               resume=args.resume, progress=progress, distributed=distributed)
        ran += list(best["settings"])
    if distributed:
        batch.barrier("jwnn-eval-done")
    import jax

    if jax.process_index() == 0:
        rep = report.write_report(out, plots=args.plots, trackers=ran)
        print(report.markdown(rep).split("\n## ", 2)[1].split("\n", 1)[1].strip())
        if best:
            print(f"\nbest sweep setting ({best['criterion']}): {best['overall']}")
        print(f"\nreport: {out / 'report.md'}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="jwnn")
    sub = parser.add_subparsers(dest="command", required=True)
    add_eval_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
