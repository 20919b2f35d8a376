"""``jwnn eval``: run trackers over clips with one set of metrics, batched and sharded for DRASiW.

    jwnn eval --clips DIR --trackers drasiw,MIL,KCF --out OUT [--set key=value ... | JSON | FILE.json]
              [--sweep n=6,8 radius=8,10 ...] [--batch/--no-batch] [--grid exact|median|HxW]
    jwnn eval --list

--set applies to each DRASiW tracker over its own preset (drasiw: the default, drasiw-paper: the
papers'); --sweep's settings are taken over the default with --set. Both read the settings grammar of
jwnn.settings: one value per key in --set, several (comma-separated) in --sweep, tuples in
brackets, e.g. --sweep n=6,8 scales=[1],[0.95,1,1.05] filter_params.alpha=0.4,0.5. --config is a
deprecated name of --set.

Writes OUT/results/<tracker>/<clip>.{txt,json} as each clip finishes, atomically; a rerun resumes
the clips done with the same settings and refuses results made with others (--force redoes them).
Then OUT/report.json, OUT/report.md and OUT/plots/ (and OUT/sweep.{json,md} with --sweep), over
the clips and trackers of this run. Trackers that are not installed here are skipped with the
reason. The console ends with the failed (tracker, clip) pairs; the exit status is 2 when none
succeeded or no tracker asked for can run. Progress bars only on a terminal (--progress forces
them); otherwise one line per finished clip. Several hosts: ``--coordinator HOST:PORT
--num-processes N --process-id I`` on each; the clips are split by process index and process 0
writes the report once all have finished.

``add_parser(subparsers)`` / ``run(args)`` plug into :mod:`jwnn.cli`.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jwnn.cli.common import add_progress, add_set, add_skip_bad_frames, progress_wanted
from jwnn.errors import ClipError, JwnnError, JwnnWarning, NeedsBoxError, SettingsError


def retina_grid(text: str):
    """``--grid``: ``exact`` (each clip its own retina), ``median`` or ``HxW`` cells."""
    if text in ("exact", "median"):
        return text
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SettingsError(f"--grid is exact, median or HxW (e.g. 40x40); got {text!r}") from None
    if min(h, w) < 1:
        raise SettingsError(f"--grid HxW needs at least 1x1 cells; got {text!r}")
    return (h, w)


def resolve_clips(paths) -> list[Path]:
    """Clip folders from ``--clips``: a folder of clips (``list_clips``) or clip paths themselves."""
    from jwnn.clips import list_clips

    out = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise ClipError(f"--clips: {p} does not exist")
        found = list_clips(p) if p.is_dir() else []
        out.extend(found if found else [p])
    return out


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``eval`` to the ``jwnn`` command line; returns its parser."""
    p = subparsers.add_parser("eval", help="evaluate trackers on clips (metrics, plots, sweeps)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--clips", nargs="+", help="a folder of clips, or clip folders / videos")
    p.add_argument("--trackers", default="drasiw,MIL", help="comma-separated names (see --list)")
    add_set(p)
    p.add_argument("--config", nargs="+", action="extend", default=None, metavar="KEY=VALUE",
                   help="deprecated: the old name of --set")
    p.add_argument("--sweep", nargs="+", action="extend", default=None, metavar="KEY=V1,V2",
                   help="also sweep DRASiW settings over this grid in one batched run (several values "
                        "comma-separated, tuples in brackets: n=6,8 scales=[1],[0.95,1,1.05])")
    p.add_argument("--criterion", default="auc", choices=("auc", "precision20", "sr"),
                   help="what the sweep's best setting maximises")
    p.add_argument("--out", help="output folder")
    p.add_argument("--batch", action=argparse.BooleanOptionalAction, default=True,
                   help="run DRASiW batched over clips (vmapped, sharded over devices)")
    p.add_argument("--grid", default="exact", help="batch retina grid: exact (per clip), median, or HxW")
    p.add_argument("--resume", action=argparse.BooleanOptionalAction, default=True,
                   help="skip clips already complete in --out with the same settings")
    p.add_argument("--force", action="store_true",
                   help="redo results in --out made with other settings (without it, resuming refuses them)")
    p.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("--seed", type=int, default=0, help="seed of every tracker")
    p.add_argument("--list", action="store_true", help="list the trackers and whether they can run here")
    p.add_argument("--coordinator", default=None, help="host:port of process 0 (several processes)")
    p.add_argument("--num-processes", type=int, default=None)
    p.add_argument("--process-id", type=int, default=None)
    add_skip_bad_frames(p)
    add_progress(p)
    p.set_defaults(func=run)
    return p


def _clip_name(path: Path) -> str:
    return path.name if path.is_dir() else path.stem


def _for_eval(error: BaseException) -> BaseException:
    if isinstance(error, NeedsBoxError):
        return NeedsBoxError(f"{error}; jwnn eval needs a ground-truth file in each clip folder")
    return error


def _print_record(rec: dict) -> None:
    """The plain line per finished clip (when there are no progress bars)."""
    if rec.get("status") == "ok":
        m = rec.get("metrics", {})
        auc, fps = m.get("auc"), m.get("fps")
        print(f"{rec['tracker']} / {rec['clip']}: ok, {rec.get('frames')} frames, auc "
              f"{'-' if auc is None else f'{auc:.3f}'}, {'-' if fps is None else f'{fps:.0f}'} fps", flush=True)
    else:
        print(f"{rec['tracker']} / {rec['clip']}: failed: {_first_line(rec.get('error', ''))}", flush=True)


def _first_line(text: str, width: int = 200) -> str:
    line = (text or "").strip().splitlines()[0] if (text or "").strip() else ""
    return line if len(line) <= width else line[: width - 3] + "..."


def tracker_config(spec, changes: dict, seed: int, option: str = "--set"):
    """The TrackerConfig a DRASiW tracker name runs with: its own preset (``drasiw`` the default,
    ``drasiw-paper`` the papers') with ``--seed`` and then ``--set`` (``changes``) applied; None for
    the other families."""
    from jwnn import settings

    if spec.family != "drasiw":
        return None
    return settings.apply(spec.factory(seed=seed).config, changes, option)


def _plans(specs, clips, configs, grid, swept, args) -> list[tuple]:
    """``(results name, settings hash, clips)`` of every result this run will write."""
    from jwnn.evaluate import batch, runner

    plans = []
    for spec in specs:
        cfg = configs[spec.name]
        if spec.jax and args.batch:
            plans += [(g.name, batch.group_hash(g), [clips[i] for i in g.clips])
                      for g in batch.plan_groups(clips, cfg, name=spec.name, grid=grid)]
        else:
            plans.append((spec.name, runner.settings_hash(spec.name, cfg, args.seed), clips))
    for name, cfg in swept:
        plans += [(g.name, batch.group_hash(g), [clips[i] for i in g.clips])
                  for g in batch.plan_groups(clips, cfg, name=name, grid=grid)]
    return plans


def _print_outcome(rep: dict, best, out: Path, missing: dict) -> None:
    """The overall table, the sweep's best setting, the report's path and every failure; raises
    JwnnError when no (tracker, clip) pair succeeded."""
    from jwnn.evaluate import report

    print(report.markdown(rep).split("\n## ", 2)[1].split("\n", 1)[1].strip())
    if best:
        print(f"\nbest sweep setting ({best['criterion']}): {best['overall']}")
    print(f"\nreport: {out / 'report.md'}")
    fails = report.failures(rep)
    done = sum(rep[t]["_overall"]["clips"] for t in rep)
    not_run = {n: why for n, why in missing.items() if why is not None}
    if fails or not_run:
        print(f"\nfailed: {len(fails)} of {len(fails) + done} (tracker, clip) pairs"
              + (f"; {len(not_run)} trackers not run" if not_run else ""))
        for n, why in not_run.items():
            print(f"  {n}: not run: {_first_line(why)}")
        for t, c, e in fails:
            print(f"  {t} / {c}: {_first_line(e)}")
    if done == 0:
        raise JwnnError(f"no (tracker, clip) pair succeeded ({len(fails)} failed, listed above)" if fails
                        else "no (tracker, clip) pair succeeded: no clip was evaluated")


def run(args) -> int:
    """Run ``jwnn eval`` from parsed arguments; returns the exit status (user errors raise JwnnError)."""
    import warnings

    from jwnn import atomic, settings
    from jwnn.evaluate import batch, registry, report, runner, sweep
    from jwnn.track import TrackerConfig

    if args.list:
        print(registry.describe())
        return 0
    if not args.clips or not args.out:
        raise SettingsError("--clips and --out are required (or --list)")
    if args.config:
        warnings.warn("--config is deprecated; use --set (the same settings)", JwnnWarning, stacklevel=2)
    option = "--set" if args.set or not args.config else "--config"
    changes = settings.parse([*(args.config or []), *(args.set or [])], option)
    grid = retina_grid(args.grid)
    try:
        specs = [registry.get(n.strip()) for n in args.trackers.split(",") if n.strip()]
    except (ValueError, KeyError) as e:
        raise SettingsError(str(e)) from None
    configs = {s.name: tracker_config(s, changes, args.seed, option) for s in specs}
    sweep_base = settings.apply(TrackerConfig(seed=args.seed), changes, option)
    grid_spec = settings.parse_grid(args.sweep) if args.sweep else None
    swept = settings.expand(sweep_base, grid_spec) if grid_spec else []  # every combination must be valid
    paths = resolve_clips(args.clips)
    missing = {s.name: s.missing() for s in specs}
    runnable = [s for s in specs if missing[s.name] is None]
    if not runnable and not grid_spec:
        why = "; ".join(f"{n}: {w}" for n, w in missing.items())
        raise JwnnError(f"no tracker asked for can run here ({why or 'none given'}); see jwnn eval --list")
    for n, why in missing.items():
        if why is not None:
            print(f"jwnn eval: skipping {n}: {why}", file=sys.stderr)
    distributed = bool(args.num_processes and args.num_processes > 1)
    if distributed:
        batch.initialize(args.coordinator, args.num_processes, args.process_id)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not distributed:  # other processes may be writing their temporary files right now
        atomic.remove_stale(out)
    load_errors: dict[str, BaseException] = {}
    clips = runner.load_clips(batch.process_share(paths) if distributed else paths,
                              lambda name, e: load_errors.__setitem__(name, _for_eval(e)))
    for c in clips:
        c.skip_bad_frames = args.skip_bad_frames
    if args.resume and not args.force:  # refuse before anything runs
        other = sorted({(name, c) for name, h, cs in _plans(runnable, clips, configs, grid, swept, args)
                        for c in runner.check_resume(out, name, cs, h, force=True)})
        if other:
            raise runner.resume_error(out, other)
    names = [s.name for s in runnable] + [n for n, _ in swept]
    for name in names:
        for cn, e in load_errors.items():
            runner.write_failure(out, name, cn, e)
    progress = progress_wanted(args)
    common = dict(resume=args.resume, force=args.force, progress=progress,
                  on_record=None if progress else _print_record)
    ran = []
    for spec in runnable:
        ran.append(spec.name)
        cfg = configs[spec.name]
        if spec.jax and args.batch:
            batch.evaluate_batch(out, clips, cfg, name=spec.name, grid=grid, **common)
        else:
            runner.run([spec.name], clips, out, config=cfg, seed=args.seed, **common)
    best = None
    if grid_spec:
        best = sweep.run_sweep(out, clips, sweep_base, grid_spec, grid_mode=grid, criterion=args.criterion, **common)
        ran += list(best["settings"])
    if distributed:
        batch.barrier("jwnn-eval-done")
    import jax

    if jax.process_index() != 0:
        return 0
    rep = report.write_report(out, plots=args.plots, trackers=ran, clips=[_clip_name(p) for p in paths])
    _print_outcome(rep, best, out, missing)
    return 0
