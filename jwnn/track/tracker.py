"""The DRASiW tracker as pure functions: ``init(frame, box) -> state``, ``step(state, frame) -> (state, output)``.

Per frame (DESIGN.md, data flow): resample the search region around the last box to retina cells,
binarise it, evaluate the whole (2R+1)^2 response map in one gather/sum, move the box to the best
window, train/forget the memory on that window, and project the memory back into a mental image
whose centre of mass is the tracked point.

Beyond the papers (each a :class:`TrackerConfig` setting, off in the ``paper`` preset):

- ``memory="two_class"``: an object and a surroundings memory on the same mapping
  (:mod:`jwnn.track.memory`); a window scores the sum of the per-RAM log ratios, read with one
  table lookup from the address map of the search region (:func:`jwnn.ram.address_map`);
- ``scales`` / ``aspect``: *probes* of the search region at several box sizes (the retina grid and
  the memory stay fixed, the cell size changes); the best probe wins with ``scale_penalty`` on any
  change, and the box size follows it at ``scale_rate``;
- ``velocity``: a constant-velocity prior that centres the search where the target is going;
- ``coarse``: one more probe at window stride ``coarse`` (a search ``coarse`` times wider), taken
  only when it beats the fine probes by ``coarse_margin``;
- ``learn_threshold``: the memory learns only while the best score is at least this share of its
  running reference (a lost or occluded target is not learned);
- ``recover``: below ``lost_threshold`` the target is lost (nothing is learned below
  ``learn_threshold``, and the box keeps its size); the following frames search as usual and also
  scan the frame, ``scan_tiles`` search regions a frame at window stride ``scan_stride`` over a
  lattice of tiles in turn, with the same memory; a tile window that scores ``reacquire`` times the
  reference and beats the usual search re-acquires the target there. One ``lax.cond``: a frame
  pays for the branch it takes.

Geometry: the retina is the initial box cut into ``h x w`` cells (``TrackerConfig.retina_for``);
cell size (pixels per cell, per axis), box position and frame size are traced values in the state,
so one compiled step serves every clip with the same retina grid and (padded) frame shape, and
``jax.vmap`` batches clips.

Layout: :func:`build` makes the static :class:`~jwnn.track.plan.Plan` of a config (:mod:`jwnn.track.plan`)
and compiles the stages of :mod:`jwnn.track.stages` over it (search, choose, move, learn, report,
recover); the records they pass are in :mod:`jwnn.track.records`.
"""
from __future__ import annotations

from functools import lru_cache, partial
from typing import Callable, NamedTuple

import jax

from jwnn import fusion
from jwnn.interface import as_box, check_box_in_frame, check_frame
from jwnn.track import stages
from jwnn.track.boxfit import colour_extent
from jwnn.track.config import TrackerConfig
from jwnn.track.plan import Probe, make_plan, probes_for
from jwnn.track.records import (ALL_OUTPUTS, BOX_ONLY, EVAL_OUTPUTS, OPTIONAL_OUTPUTS, StepOutput, TrackerState,
                                as_outputs, mask_shape)
from jwnn.track.sampling import sample_region

__all__ = ["TrackerState", "StepOutput", "DRASiWTracker", "OPTIONAL_OUTPUTS", "ALL_OUTPUTS", "BOX_ONLY",
           "EVAL_OUTPUTS", "as_outputs", "mask_shape", "Probe", "probes_for", "colour_extent", "sample_region",
           "build", "check_start", "make_tracker", "start"]


class DRASiWTracker(NamedTuple):
    """A built tracker: pure ``init`` / ``step`` (jit-compiled) plus its static pieces."""

    config: TrackerConfig
    retina: tuple  # (h, w) cells
    init: Callable  # init(frame, box) -> TrackerState
    step: Callable  # step(state, frame) -> (TrackerState, StepOutput)
    output: Callable  # output(state) -> StepOutput of the current memory (frame 0)
    jittable: bool  # False when the filter runs on the host (GrabCut, via pure_callback)
    outputs: frozenset = ALL_OUTPUTS  # the optional StepOutput fields its step computes
    batch_step: Callable | None = None  # batch_step(states, frames): ``step`` over a leading clip axis
    seg_cells: int = 0  # the pixel-colour segmenter's grid when its step makes the mask (0: no segmenter)
    barriers: bool = True  # jwnn.fusion.ENABLED when it was built

    def key(self) -> tuple:
        """What its traces read, the same in every process (:func:`jwnn.programs.compile`'s key)."""
        return ("drasiw", repr(self.config), self.retina, tuple(sorted(self.outputs)), self.barriers)


def build(config: TrackerConfig, retina: tuple, outputs=None) -> DRASiWTracker:
    """Build (once per config, retina grid and ``outputs``) the tracker's pure, jit-compiled functions.

    ``outputs``: which of :data:`OPTIONAL_OUTPUTS` the step computes (None: all of them); the
    others are None in its StepOutput. The box, the state and every always-present field are the
    same whatever is asked (tests/test_outputs.py).
    """
    return _build(config, tuple(int(v) for v in retina), as_outputs(outputs), fusion.ENABLED)


@lru_cache(maxsize=32)
def _build(config: TrackerConfig, retina: tuple, outputs: frozenset, barriers: bool) -> DRASiWTracker:
    """The :class:`DRASiWTracker` of ``config`` on ``retina (h, w)`` cells computing ``outputs``: the
    stages' ``init``, ``step`` and ``output`` jit-compiled over its plan (closed over, not traced).
    Everything a trace reads is in this key: the config (every setting of the step), the grid, the
    outputs, and ``barriers``, :data:`jwnn.fusion.ENABLED` (a process-wide switch of the fusion
    barriers for measuring them, read when the step is traced)."""
    plan = make_plan(config, retina, outputs)
    return DRASiWTracker(config, plan.retina, jax.jit(partial(stages.init, plan)), jax.jit(partial(stages.step, plan)),
                         jax.jit(partial(stages.output, plan)), plan.filt.jittable, outputs,
                         jax.jit(partial(stages.batch_step, plan)), plan.seg_cells, barriers)


def make_tracker(config: TrackerConfig, box, outputs=None) -> DRASiWTracker:
    """The built tracker for a first box (its retina grid follows from ``config.retina.max_cells``);
    ``outputs`` as in :func:`build`."""
    box = as_box(box)
    return build(config, config.retina_for(box[2:]), outputs)


def check_start(frame, box) -> tuple:
    """The first frame and box, checked (a clear error naming what is wrong): ``(frame, box)``."""
    frame = check_frame(frame)
    box = as_box(box)
    check_box_in_frame(box, frame.shape)
    return frame, box


def start(config: TrackerConfig, frame, box, outputs=None):
    """Validate the first frame and box, build the tracker and return ``(tracker, state)``."""
    frame, box = check_start(frame, box)
    trk = make_tracker(config, box, outputs)
    return trk, trk.init(frame, box)
