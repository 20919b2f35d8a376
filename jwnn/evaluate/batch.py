"""Batched DRASiW evaluation: one compiled step vmapped over clips, the clip axis sharded over devices.

The lanes themselves (the lockstep run, padding, lane count, the compiled sharded step) are the
scheduler's, :func:`jwnn.evaluate.lanes.run_lanes` (re-exported here as ``run_groups``); this module plans
the groups, splits the clips over hosts and writes the result records.

Representation. The tracker's state carries its geometry as traced values (box position, box size,
real frame size; the cell size is box size / retina cells), so clips that share one retina grid
``(h, w)`` in cells share one compiled step. A batch is therefore a *group*: one TrackerConfig, one
retina grid, clips whose frames are edge-padded to the group's largest ``(H, W)`` (the real size in
the state keeps the box inside the real frame and marks cells outside it; edge padding makes the
reads equal to the clamped reads of the real frame alone), and a mask per lane and step (a masked
lane keeps its state). Grids (``grid=``):

- ``"exact"`` (default): group clips by their own grid ``config.retina_for(first box)``; every clip is
  tracked exactly as alone (same cells, same mapping), one compilation per distinct grid.
- ``"median"`` or ``(h, w)``: one grid for all clips (one compilation); each clip's cell size is its
  box size / grid, per axis, so a clip whose own grid differs is resampled to other cells (anisotropic
  for other aspect ratios) and its search range ``R * cell`` changes with it (smaller boxes get finer
  cells and a shorter reach). That is the accuracy cost; ``experiments/evaluate_all.py`` measures it.

Sharding: the lane axis of every array (state leaves, frames, mask) is sharded over a 1-D
``jax.sharding.Mesh`` of the local devices (axis ``"clips"``) with ``NamedSharding`` under ``jit``;
the lane count is a multiple of the device count (idle lanes are masked). A lane tracks its group's
clips one after the other (longest first): when a clip ends, the next one is initialised in that
lane while the other lanes step, so clips of different lengths do not leave lanes idle; the default
lane count is the fewest for which the longest clip bounds the run (:func:`lane_count`). Several hosts:
:func:`initialize` (``jax.distributed.initialize``) and :func:`process_share` (clips split by
``jax.process_index()``); each process runs its share on its own devices and writes its results
into the shared output folder, which the report then gathers.

Frames of all clips are decoded once per time step (in threads, one step ahead) and shared by every
group, so a sweep over K settings decodes each frame once. Timing: a group's step time is shared
equally by its active clips; a clip's ``fps`` = frames stepped after the first / its share
(:mod:`jwnn.timing`; compilation and decoding apart).
"""
from __future__ import annotations

from typing import Sequence

import jax
import numpy as np

from jwnn.clips import Clip
from jwnn.timing import Timing
from jwnn.track import TrackerConfig, build
from jwnn.track import mask as track_mask
from jwnn.evaluate.lanes import AXIS, BatchClipResult, Group, lane_count, pad_into
from jwnn.evaluate.lanes import run_lanes as run_groups

__all__ = ["AXIS", "BatchClipResult", "Group", "build", "common_retina", "lane_count", "natural_retina", "pad_into",
           "plan_groups", "run_batch", "run_groups", "evaluate_batch", "evaluate_groups", "group_hash", "record_for",
           "initialize", "process_share", "barrier"]


def natural_retina(config: TrackerConfig, clip: Clip) -> tuple:
    return config.retina_for(clip.first_box[2:])


def common_retina(config: TrackerConfig, clips: Sequence[Clip], grid) -> tuple:
    """The one grid of a ``"median"`` or ``(h, w)`` batch."""
    if isinstance(grid, str):
        if grid != "median":
            raise ValueError(f"grid must be 'exact', 'median' or (h, w); got {grid!r}")
        r = np.array([natural_retina(config, c) for c in clips])
        return (int(np.round(np.median(r[:, 0]))), int(np.round(np.median(r[:, 1]))))
    g = tuple(int(v) for v in grid)
    if len(g) != 2 or min(g) < 1:
        raise ValueError(f"a grid (h, w) is two positive cell counts; got {grid!r}")
    return g


def plan_groups(clips: Sequence[Clip], config: TrackerConfig, *, name: str = "drasiw", grid="exact",
                indices: Sequence[int] | None = None) -> list[Group]:
    """Groups for one config over ``clips`` (``indices``: which of them; default all)."""
    idx = list(range(len(clips))) if indices is None else list(indices)
    if not idx:
        return []
    if isinstance(grid, str) and grid == "exact":
        by: dict[tuple, list] = {}
        for i in idx:
            by.setdefault(natural_retina(config, clips[i]), []).append(i)
        return [Group(name, config, r, ix, "exact") for r, ix in by.items()]
    r = common_retina(config, [clips[i] for i in idx], grid)
    return [Group(name, config, r, idx, "median" if grid == "median" else f"{r[0]}x{r[1]}")]


# ----------------------------------------------------------------------------- multi-host helpers
def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None) -> None:
    """``jax.distributed.initialize`` once (no-op for a single process or when already done)."""
    if num_processes is None or num_processes <= 1:
        return
    if jax.distributed.is_initialized():  # the initialize call raises when called twice
        return
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                               process_id=process_id)


def process_share(items: Sequence) -> list:
    """This process's share of ``items``: every ``process_count``-th starting at ``process_index``."""
    return list(items)[jax.process_index()::jax.process_count()]


def barrier(name: str) -> None:
    """Wait until every process reaches ``name`` (no-op for one process)."""
    if jax.process_count() <= 1:
        return
    from jax.experimental import multihost_utils

    multihost_utils.sync_global_devices(name)



def run_batch(clips: Sequence[Clip], config: TrackerConfig | None = None, *, name: str = "drasiw",
              grid="exact", devices=None, lanes: int | None = None, progress: bool = True,
              on_done=None, on_fail=None):
    """One config over ``clips``, batched (see the module doc for ``grid``, :func:`run_groups`)."""
    config = config or TrackerConfig()
    groups = plan_groups(clips, config, name=name, grid=grid)
    return run_groups(clips, groups, devices=devices, lanes=lanes, progress=progress, on_done=on_done,
                      on_fail=on_fail)


# ----------------------------------------------------------------------------- with result files
def group_hash(group: Group) -> str:
    """The runner's :func:`~jwnn.evaluate.runner.settings_hash` of a group's results."""
    from jwnn.evaluate.runner import settings_hash

    return settings_hash(group.name, group.config, group.config.retina.seed, group.grid)


def record_for(group: Group, clip: Clip, r: BatchClipResult) -> tuple[np.ndarray, dict]:
    """The runner's JSON record for a batched clip (metrics, timing, settings, batch layout)."""
    from jwnn.evaluate.runner import SR_RADIUS, clip_metrics

    masks = None if r.cells is None else track_mask.for_clip(r.cells, r.boxes, clip)
    m = clip_metrics(r.boxes, clip, r.mi_centres, masks)
    per_frame = m.pop("per_frame")
    t = Timing(len(clip), r.seconds, group.compile_seconds, 0.0, "batch").record()
    t["compile_seconds_of"] = "the group"  # one compilation shared by the group's clips
    m["fps"] = t["fps"]
    cell = (float(clip.first_box[3]) / group.retina[0], float(clip.first_box[2]) / group.retina[1])
    rec = {"mode": "batch", "sr_radius": SR_RADIUS, "metrics": m, "timing": t,
           "per_frame": per_frame, "settings": group.config.to_dict(), "settings_hash": group_hash(group),
           "batch": {"grid": group.grid, "retina": list(group.retina), "cell": list(cell),
                     "natural_retina": list(natural_retina(group.config, clip)),
                     "lanes": group.lanes, "devices": jax.local_device_count(),
                     "process": jax.process_index(), "processes": jax.process_count()}}
    return r.boxes, rec


def evaluate_groups(out, clips: Sequence[Clip], groups: Sequence[Group], *, resume: bool = True,
                    force: bool = False, devices=None, lanes: int | None = None, progress: bool = True,
                    on_record=None) -> dict[str, dict[str, dict]]:
    """:func:`run_groups` writing each clip's result files as it finishes (runner layout), resuming
    (clips complete with the same settings are dropped from the groups first; results made with
    other settings refuse the run unless ``force``, :func:`~jwnn.evaluate.runner.check_resume``),
    recording failures and calling ``on_record(record)`` for each record written."""
    from jwnn.evaluate import runner

    records: dict[str, dict[str, dict]] = {}
    note = on_record or (lambda rec: None)
    if resume:
        for g in groups:
            runner.check_resume(out, g.name, [clips[ci] for ci in g.clips], group_hash(g), force)
    todo = []
    for g in groups:
        keep = []
        h = group_hash(g)
        for ci in g.clips:
            c = clips[ci]
            if resume and runner.is_complete(out, g.name, c.name, len(c), h):
                records.setdefault(g.name, {})[c.name] = runner.read_record(out, g.name, c.name)
            else:
                keep.append(ci)
        if keep:
            todo.append(Group(g.name, g.config, g.retina, keep, g.grid))

    def done(g, ci, r):
        boxes, rec = record_for(g, clips[ci], r)
        records.setdefault(g.name, {})[clips[ci].name] = runner.write_result(out, g.name, clips[ci], boxes, rec)
        note(records[g.name][clips[ci].name])

    def failed(g, ci, e):
        records.setdefault(g.name, {})[clips[ci].name] = runner.write_failure(out, g.name, clips[ci].name, e,
                                                                              group_hash(g))
        note(records[g.name][clips[ci].name])

    run_groups(clips, todo, devices=devices, lanes=lanes, progress=progress, on_done=done, on_fail=failed)
    return records


def evaluate_batch(out, clips: Sequence, config: TrackerConfig | None = None, *, name: str = "drasiw",
                   grid="exact", resume: bool = True, force: bool = False, devices=None,
                   lanes: int | None = None, progress: bool = True, distributed: bool = False,
                   on_record=None) -> dict[str, dict[str, dict]]:
    """Batched DRASiW evaluation of ``clips`` (Clip objects or paths) into ``out``.

    ``distributed=True``: this process takes only its :func:`process_share` of the clips (call
    :func:`initialize` first); the others write theirs into the same ``out``.
    """
    from jwnn.evaluate import runner

    config = config or TrackerConfig()
    if distributed:
        clips = process_share(clips)
    records: dict[str, dict[str, dict]] = {name: {}}
    loaded = runner.load_clips(clips, lambda cn, e: records[name].__setitem__(
        cn, runner.write_failure(out, name, cn, e)))
    groups = plan_groups(loaded, config, name=name, grid=grid)
    for k, v in evaluate_groups(out, loaded, groups, resume=resume, force=force, devices=devices, lanes=lanes,
                                progress=progress, on_record=on_record).items():
        records.setdefault(k, {}).update(v)
    return records
