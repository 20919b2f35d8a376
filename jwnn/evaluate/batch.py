"""Batched DRASiW evaluation: one compiled step vmapped over clips, the clip axis sharded over devices.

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

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm.auto import tqdm

from jwnn.clips import Clip
from jwnn.timing import Timing, now
from jwnn.track import TrackerConfig, build
from jwnn.track import mask as track_mask

AXIS = "clips"


@dataclass
class Group:
    """One compiled batch: a tracker name (results folder), a config, a retina grid and its clips."""

    name: str
    config: TrackerConfig
    retina: tuple  # (h, w) cells
    clips: list  # indices into the clip list
    grid: str = "exact"
    lanes: int = 0  # parallel lanes (a multiple of the device count); each tracks clips in turn
    compile_seconds: float = 0.0
    init_seconds: float = 0.0
    step_seconds: float = 0.0
    frames: int = 0
    error: str | None = None


class BatchClipResult(NamedTuple):
    """One clip's track from a batched run."""

    boxes: np.ndarray  # [T, 4]
    mi_centres: np.ndarray  # [T, 2]
    seconds: float  # this clip's share of the group's step time (compilation excluded)
    group: Group
    cells: np.ndarray | None = None  # [T, h, w] bool object masks in retina cells (jwnn.track.mask)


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


# ----------------------------------------------------------------------------- compiled group functions
def _mesh(devices) -> Mesh:
    return Mesh(np.array(list(devices)), (AXIS,))


_COMPILED: dict = {}


def _compiled(group: Group, mesh: Mesh):
    """``(tracker, vinit, vstep, sharding)`` for a group's config and grid on ``mesh`` (cached, so a
    second run with the same settings reuses the compilation)."""
    key = (group.config, tuple(group.retina), tuple(mesh.devices.flat))
    if key not in _COMPILED:
        if len(_COMPILED) >= 32:
            _COMPILED.pop(next(iter(_COMPILED)))
        _COMPILED[key] = _make_compiled(group, mesh)
    return _COMPILED[key]


def _make_compiled(group: Group, mesh: Mesh):
    trk = build(group.config, group.retina)
    sh = NamedSharding(mesh, PartitionSpec(AXIS))
    cells = lambda o: o.mask  # [h, w] the step's object mask in retina cells

    def init1(frame, box, hw):
        state = trk.init(frame, box, hw)
        o = trk.output(state)
        return state, o.box, o.mi_centre, cells(o)

    def step1(state, frame, m):
        new, o = trk.step(state, frame)
        kept = jax.tree_util.tree_map(lambda a, b: jnp.where(m, a, b), new, state)
        return kept, o.box, o.mi_centre, cells(o)

    def select1(m, a, b):
        return jax.tree_util.tree_map(lambda x, y: jnp.where(m, x, y), a, b)

    vinit = jax.jit(jax.vmap(init1), in_shardings=(sh, sh, sh), out_shardings=sh)
    vstep = jax.jit(jax.vmap(step1), in_shardings=(sh, sh, sh), out_shardings=sh)
    vselect = jax.jit(jax.vmap(select1), in_shardings=(sh, sh, sh), out_shardings=sh)
    return trk, vinit, vstep, vselect, sh


# ----------------------------------------------------------------------------- the lockstep run
def pad_into(dst: np.ndarray, frame: np.ndarray) -> None:
    """Copy ``frame [h, w, 3]`` into ``dst [H, W, 3]``, repeating its last row and column (edge
    padding): the tracker clamps reads to the array, so a padded frame reads exactly what the real
    one reads alone, and a clip batched with larger frames is tracked as it is alone."""
    h, w = frame.shape[:2]
    dst[:h, :w] = frame
    if w < dst.shape[1]:
        dst[:h, w:] = frame[:, w - 1 : w]
    if h < dst.shape[0]:
        dst[h:] = dst[h - 1 : h]


def lane_count(lengths: Sequence[int], devices: int, lanes: int | None = None) -> int:
    """Lanes of a group: ``lanes`` if given, else enough that the longest clip bounds the run time
    (``ceil(sum / max)``, at most one per clip); rounded up to a multiple of the device count."""
    n = len(lengths)
    if lanes is None:
        lanes = min(n, max(1, math.ceil(sum(lengths) / max(lengths))))
    lanes = max(1, min(int(lanes), n))
    return -(-lanes // devices) * devices


@dataclass
class _GroupRun:
    """A group while it runs: its compiled functions, lane schedule, padded frame size, per-clip
    outputs ``{clip: (boxes [T, 4], MI centres [T, 2], cells [T, h, w])}`` and step-time shares."""

    g: Group
    comp: tuple  # (tracker, vinit, vstep, vselect, sharding) of :func:`_compiled`
    lanes: "_Lanes"
    H: int
    W: int
    out: dict
    share: dict  # {clip: seconds of the group's step time}
    state: object = None  # the lanes' TrackerState (device, sharded)
    stepped: bool = False  # the step has compiled (its first call was timed as compilation)
    reported: set = field(default_factory=set)  # clips whose failure was reported
    frames: np.ndarray | None = None  # [lanes, H, W, 3] host buffer, refilled every step


class _Lanes:
    """Which clip and frame each lane of a group works on; a lane takes the next clip of the queue
    (longest first) when its clip ends or fails."""

    def __init__(self, order, n_lanes, lengths):
        self.queue = list(order)
        self.lengths = lengths
        self.clip = [-1] * n_lanes
        self.t = [0] * n_lanes
        for k in range(n_lanes):
            self.refill(k)

    def refill(self, k):
        self.clip[k] = self.queue.pop(0) if self.queue else -1
        self.t[k] = 0

    def current(self):
        return list(zip(self.clip, self.t))

    def advance(self, failed):
        for k, ci in enumerate(self.clip):
            if ci < 0:
                continue
            self.t[k] += 1
            if self.t[k] >= self.lengths[ci] or ci in failed:
                self.refill(k)

    def drop_failed(self, failed):
        for k, ci in enumerate(self.clip):
            while self.clip[k] >= 0 and self.clip[k] in failed:
                self.refill(k)

    @property
    def busy(self):
        return any(ci >= 0 for ci in self.clip)


def run_groups(
    clips: Sequence[Clip],
    groups: Sequence[Group],
    *,
    devices=None,
    lanes: int | None = None,
    progress: bool = True,
    on_done: Callable[[Group, int, BatchClipResult], None] | None = None,
    on_fail: Callable[[Group, int, BaseException | str], None] | None = None,
    threads: int | None = None,
) -> dict[tuple[str, str], BatchClipResult]:
    """Run every group in lockstep; returns ``{(group.name, clip.name): result}``.

    Each group has :func:`lane_count` lanes (``lanes`` overrides); a lane tracks its clips one after
    the other, so clips of different lengths keep the lanes busy (a new clip is initialised in its
    lane while the others step). ``on_done(group, clip_index, result)`` is called as soon as a clip's
    last frame is tracked; ``on_fail(group, clip_index, error)`` when a clip fails (a frame does not
    decode, or its group does not compile or run); the other clips go on.
    """
    devices = list(jax.local_devices() if devices is None else devices)
    mesh = _mesh(devices)
    nd = len(devices)
    lengths = [len(c) for c in clips]
    failed: dict[int, BaseException] = {}
    results: dict[tuple[str, str], BatchClipResult] = {}
    live = []
    for g in groups:
        if not g.clips:
            continue
        order = sorted(g.clips, key=lambda ci: -lengths[ci])
        L = lane_count([lengths[ci] for ci in g.clips], nd, lanes)
        g.lanes = L
        try:
            comp = _compiled(g, mesh)
        except Exception as e:  # noqa: BLE001
            g.error = f"{type(e).__name__}: {e}"
            for ci in g.clips:
                on_fail and on_fail(g, ci, e)
            continue
        H = max(clips[ci].frame_shape[0] for ci in g.clips)
        W = max(clips[ci].frame_shape[1] for ci in g.clips)
        out = {ci: (np.full((lengths[ci], 4), np.nan), np.full((lengths[ci], 2), np.nan),
                    np.zeros((lengths[ci], *g.retina), bool)) for ci in g.clips}
        live.append(_GroupRun(g, comp, _Lanes(order, L, lengths), H, W, out, {ci: 0.0 for ci in g.clips}))
    if not live:
        return results

    def decode(ci, t):
        if ci in failed:
            return None
        try:
            return clips[ci].frame(t)
        except Exception as e:  # noqa: BLE001
            return e

    def requests():
        return sorted({(ci, t) for L in live if L.g.error is None for ci, t in L.lanes.current() if ci >= 0})

    def report_fail(ci, e):
        for L in live:
            g = L.g
            if ci in L.out and g.error is None and ci not in L.reported:
                L.reported.add(ci)
                on_fail and on_fail(g, ci, e)

    pool = ThreadPoolExecutor(max_workers=threads or min(4, os.cpu_count() or 1))
    pending = {r: pool.submit(decode, *r) for r in requests()}
    bar = tqdm(total=sum(lengths[ci] for L in live for ci in L.g.clips), desc="batch", unit="frame",
               disable=not progress)
    dummy_box = np.array([0, 0, 8, 8], np.float32)
    try:
        while any(L.lanes.busy and L.g.error is None for L in live):
            frames = {}
            for r, f in pending.items():
                fr = f.result()
                if isinstance(fr, BaseException):
                    failed[r[0]] = fr
                    report_fail(r[0], fr)
                elif fr is not None:
                    frames[r] = fr
            for L in live:
                L.lanes.drop_failed(failed)
            missing = [r for r in requests() if r not in frames]  # lanes that moved to a new clip
            for r in missing:
                fr = decode(*r)
                if isinstance(fr, BaseException):
                    failed[r[0]] = fr
                    report_fail(r[0], fr)
                elif fr is not None:
                    frames[r] = fr
            cur = {id(L): L.lanes.current() for L in live}
            for L in live:  # advance now, so the next frames decode while this step runs
                L.lanes.advance(failed)
            pending = {r: pool.submit(decode, *r) for r in requests()}
            for L in live:
                g = L.g
                if g.error is not None:
                    continue
                trk, vinit, vstep, vselect, sh = L.comp
                lane = cur[id(L)]
                n = len(lane)
                if L.frames is None:  # one host buffer per group, refilled every step
                    L.frames = np.zeros((n, L.H, L.W, 3), np.uint8)
                batch = L.frames  # idle lanes keep stale pixels: they are masked
                new = np.zeros(n, bool)
                run = np.zeros(n, bool)
                for k, (ci, t) in enumerate(lane):
                    fr = frames.get((ci, t)) if ci >= 0 else None
                    if fr is None or ci in failed:
                        continue
                    pad_into(batch[k], fr)
                    (new if t == 0 else run)[k] = True
                if not (new.any() or run.any()):
                    continue
                try:
                    box = np.zeros((n, 4))
                    mi = np.zeros((n, 2))
                    cm = np.zeros((n, *g.retina), bool)
                    if run.any():
                        t0 = now()
                        state, b, m, c = vstep(L.state, batch, run)
                        b, m, c = np.asarray(b), np.asarray(m), np.asarray(c)
                        dt = now() - t0
                        if not L.stepped:  # compiled on this call: time a second (pure) call
                            L.stepped = True
                            g.compile_seconds += dt
                            t0 = now()
                            jax.block_until_ready(vstep(L.state, batch, run))
                            dt = now() - t0
                        g.step_seconds += dt
                        g.frames += int(run.sum())
                        for k in np.flatnonzero(run):
                            L.share[lane[k][0]] += dt / run.sum()
                        box[run], mi[run], cm[run] = b[run], m[run], c[run]
                        L.state = state
                    if new.any():
                        t0 = now()
                        b0 = np.stack([clips[ci].first_box if ok else dummy_box
                                       for (ci, _), ok in zip(lane, new)]).astype(np.float32)
                        hw = np.array([clips[ci].frame_shape if ok else (L.H, L.W)
                                       for (ci, _), ok in zip(lane, new)], np.float32)
                        s0, b, m, c = vinit(batch, b0, hw)
                        L.state = s0 if L.state is None else vselect(new, s0, L.state)
                        b, m, c = np.asarray(b), np.asarray(m), np.asarray(c)
                        box[new], mi[new], cm[new] = b[new], m[new], c[new]
                        g.init_seconds += now() - t0
                except Exception as e:  # noqa: BLE001 - the group fails, the others go on
                    g.error = f"{type(e).__name__}: {e}"
                    for ci in g.clips:
                        if ci not in failed and (g.name, clips[ci].name) not in results:
                            on_fail and on_fail(g, ci, e)
                    continue
                active = new | run
                bar.update(int(active.sum()))
                for k in np.flatnonzero(active):
                    ci, t = lane[k]
                    L.out[ci][0][t] = box[k]
                    L.out[ci][1][t] = mi[k]
                    L.out[ci][2][t] = cm[k]
                    if t == lengths[ci] - 1:
                        r = BatchClipResult(L.out[ci][0], L.out[ci][1], float(L.share[ci]), g,
                                            L.out[ci][2])
                        results[(g.name, clips[ci].name)] = r
                        on_done and on_done(g, ci, r)
    finally:
        for f in pending.values():
            f.cancel()
        pool.shutdown(wait=True)
        bar.close()
    return results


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

    return settings_hash(group.name, group.config, group.config.seed, group.grid)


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
