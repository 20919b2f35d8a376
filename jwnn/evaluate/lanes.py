"""The lane scheduler of batched evaluation: many clips of any length stepped in lockstep lanes.

A :class:`Group` is one config and retina grid; a lane tracks its group's clips one after the
other (longest first), frames decoded in threads one step ahead and edge-padded to the group's
largest frame (:func:`pad_into`), the lane axis sharded over the local devices (mesh axis
:data:`AXIS`). Each step is one compiled call of the ``vmap``-ed step; a masked lane keeps its
state. :func:`run_lanes` calls ``on_done`` as each clip finishes and ``on_fail`` when one fails.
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

from jwnn.clips.clip import Clip
from jwnn.timing import now
from jwnn.track.config import TrackerConfig
from jwnn.track.tracker import build, mask_shape

AXIS = "clips"  # the mesh axis the lanes are sharded over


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
    cells: np.ndarray | None = None  # [T, h, w] bool object masks over the box (tracker.mask_shape)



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
class GroupRun:
    """A group while it runs: its compiled functions, lane schedule, padded frame size, per-clip
    outputs ``{clip: (boxes [T, 4], MI centres [T, 2], cells [T, h, w])}`` and step-time shares."""

    g: Group
    comp: tuple  # (tracker, vinit, vstep, vselect, sharding) of :func:`_compiled`
    lanes: "LaneSchedule"
    H: int
    W: int
    out: dict
    share: dict  # {clip: seconds of the group's step time}
    state: object = None  # the lanes' TrackerState (device, sharded)
    stepped: bool = False  # the step has compiled (its first call was timed as compilation)
    reported: set = field(default_factory=set)  # clips whose failure was reported
    frames: np.ndarray | None = None  # [lanes, H, W, 3] host buffer, refilled every step


class LaneSchedule:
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


def _start(g: Group, clips, lengths, mesh, nd: int, lanes, on_fail) -> GroupRun | None:
    """A group's :class:`GroupRun` (None when it has no clips or does not compile: ``on_fail`` for each)."""
    if not g.clips:
        return None
    order = sorted(g.clips, key=lambda ci: -lengths[ci])
    g.lanes = lane_count([lengths[ci] for ci in g.clips], nd, lanes)
    try:
        comp = _compiled(g, mesh)
    except Exception as e:  # noqa: BLE001
        g.error = f"{type(e).__name__}: {e}"
        for ci in g.clips:
            on_fail and on_fail(g, ci, e)
        return None
    H = max(clips[ci].frame_shape[0] for ci in g.clips)
    W = max(clips[ci].frame_shape[1] for ci in g.clips)
    out = {ci: (np.full((lengths[ci], 4), np.nan), np.full((lengths[ci], 2), np.nan),
                np.zeros((lengths[ci], *mask_shape(g.config, g.retina)), bool)) for ci in g.clips}
    return GroupRun(g, comp, LaneSchedule(order, g.lanes, lengths), H, W, out, {ci: 0.0 for ci in g.clips})


class _Run:
    """One :func:`run_lanes` call: the clips, the live groups, failures, results and callbacks."""

    def __init__(self, clips, live, lengths, on_done, on_fail):
        self.clips, self.live, self.lengths = clips, live, lengths
        self.on_done, self.on_fail = on_done, on_fail
        self.failed: dict[int, BaseException] = {}
        self.results: dict[tuple[str, str], BatchClipResult] = {}

    def decode(self, ci, t):
        if ci in self.failed:
            return None
        try:
            return self.clips[ci].frame(t)
        except Exception as e:  # noqa: BLE001
            return e

    def requests(self):
        return sorted({(ci, t) for gr in self.live if gr.g.error is None for ci, t in gr.lanes.current() if ci >= 0})

    def fail(self, ci, e):
        self.failed[ci] = e
        for gr in self.live:
            g = gr.g
            if ci in gr.out and g.error is None and ci not in gr.reported:
                gr.reported.add(ci)
                self.on_fail and self.on_fail(g, ci, e)

    def take(self, frames: dict, r, fr) -> None:
        if isinstance(fr, BaseException):
            self.fail(r[0], fr)
        elif fr is not None:
            frames[r] = fr

    def gather(self, pending: dict) -> dict:
        """This step's frames ``{(clip, t): frame}``: those decoded ahead, then any lane that moved to
        a new clip (failed clips dropped from the lanes)."""
        frames = {}
        for r, f in pending.items():
            self.take(frames, r, f.result())
        for gr in self.live:
            gr.lanes.drop_failed(self.failed)
        for r in [r for r in self.requests() if r not in frames]:
            self.take(frames, r, self.decode(*r))
        return frames

    def group_failed(self, g: Group, e: BaseException) -> None:
        g.error = f"{type(e).__name__}: {e}"
        for ci in g.clips:
            if ci not in self.failed and (g.name, self.clips[ci].name) not in self.results:
                self.on_fail and self.on_fail(g, ci, e)

    def record(self, gr: GroupRun, lane, active, box, mi, cm) -> None:
        """Store the active lanes' outputs; a clip whose last frame this was is done (``on_done``)."""
        for k in np.flatnonzero(active):
            ci, t = lane[k]
            gr.out[ci][0][t] = box[k]
            gr.out[ci][1][t] = mi[k]
            gr.out[ci][2][t] = cm[k]
            if t == self.lengths[ci] - 1:
                r = BatchClipResult(gr.out[ci][0], gr.out[ci][1], float(gr.share[ci]), gr.g, gr.out[ci][2])
                self.results[(gr.g.name, self.clips[ci].name)] = r
                self.on_done and self.on_done(gr.g, ci, r)


def _fill(gr: GroupRun, lane, frames: dict, failed) -> tuple:
    """The group's frame buffer for this step and its new / running lane masks."""
    n = len(lane)
    if gr.frames is None:  # one host buffer per group, refilled every step
        gr.frames = np.zeros((n, gr.H, gr.W, 3), np.uint8)
    new, run = np.zeros(n, bool), np.zeros(n, bool)
    for k, (ci, t) in enumerate(lane):  # idle lanes keep stale pixels: they are masked
        fr = frames.get((ci, t)) if ci >= 0 else None
        if fr is None or ci in failed:
            continue
        pad_into(gr.frames[k], fr)
        (new if t == 0 else run)[k] = True
    return gr.frames, new, run


def _step_lanes(gr: GroupRun, lane, batch, run, box, mi, cm) -> None:
    """The running lanes' step (its first call timed as compilation, then a second pure call timed)."""
    g = gr.g
    _, _, vstep, _, _ = gr.comp
    t0 = now()
    state, b, m, c = vstep(gr.state, batch, run)
    b, m, c = np.asarray(b), np.asarray(m), np.asarray(c)
    dt = now() - t0
    if not gr.stepped:  # compiled on this call: time a second (pure) call
        gr.stepped = True
        g.compile_seconds += dt
        t0 = now()
        jax.block_until_ready(vstep(gr.state, batch, run))
        dt = now() - t0
    g.step_seconds += dt
    g.frames += int(run.sum())
    for k in np.flatnonzero(run):
        gr.share[lane[k][0]] += dt / run.sum()
    box[run], mi[run], cm[run] = b[run], m[run], c[run]
    gr.state = state


def _init_lanes(gr: GroupRun, lane, batch, new, clips, box, mi, cm) -> None:
    """Lanes that start a clip: initialised on its frame 0, the other lanes' states kept."""
    _, vinit, _, vselect, _ = gr.comp
    t0 = now()
    dummy_box = np.array([0, 0, 8, 8], np.float32)
    b0 = np.stack([clips[ci].first_box if ok else dummy_box for (ci, _), ok in zip(lane, new)]).astype(np.float32)
    hw = np.array([clips[ci].frame_shape if ok else (gr.H, gr.W) for (ci, _), ok in zip(lane, new)], np.float32)
    s0, b, m, c = vinit(batch, b0, hw)
    gr.state = s0 if gr.state is None else vselect(new, s0, gr.state)
    b, m, c = np.asarray(b), np.asarray(m), np.asarray(c)
    box[new], mi[new], cm[new] = b[new], m[new], c[new]
    gr.g.init_seconds += now() - t0


def _step_group(R: _Run, gr: GroupRun, lane, frames: dict) -> int:
    """One step of one group's lanes; returns the frames it tracked."""
    g = gr.g
    batch, new, run = _fill(gr, lane, frames, R.failed)
    if not (new.any() or run.any()):
        return 0
    n = len(lane)
    box, mi = np.zeros((n, 4)), np.zeros((n, 2))
    cm = np.zeros((n, *mask_shape(g.config, g.retina)), bool)
    try:
        if run.any():
            _step_lanes(gr, lane, batch, run, box, mi, cm)
        if new.any():
            _init_lanes(gr, lane, batch, new, R.clips, box, mi, cm)
    except Exception as e:  # noqa: BLE001 - the group fails, the others go on
        R.group_failed(g, e)
        return 0
    active = new | run
    R.record(gr, lane, active, box, mi, cm)
    return int(active.sum())


def run_lanes(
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
    lengths = [len(c) for c in clips]
    live = [gr for gr in (_start(g, clips, lengths, mesh, len(devices), lanes, on_fail) for g in groups) if gr]
    R = _Run(clips, live, lengths, on_done, on_fail)
    if not live:
        return R.results
    pool = ThreadPoolExecutor(max_workers=threads or min(4, os.cpu_count() or 1))
    pending = {r: pool.submit(R.decode, *r) for r in R.requests()}
    bar = tqdm(total=sum(lengths[ci] for gr in live for ci in gr.g.clips), desc="batch", unit="frame",
               disable=not progress)
    try:
        while any(gr.lanes.busy and gr.g.error is None for gr in live):
            frames = R.gather(pending)
            cur = {id(gr): gr.lanes.current() for gr in live}
            for gr in live:  # advance now, so the next frames decode while this step runs
                gr.lanes.advance(R.failed)
            pending = {r: pool.submit(R.decode, *r) for r in R.requests()}
            for gr in live:
                if gr.g.error is None:
                    bar.update(_step_group(R, gr, cur[id(gr)], frames))
    finally:
        for f in pending.values():
            f.cancel()
        pool.shutdown(wait=True)
        bar.close()
    return R.results
