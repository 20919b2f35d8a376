"""A simulated follower ("Can you follow that guy?"): a virtual camera that the servo law moves over a clip.

The clip's full frame is the world; the robot's camera sees only a window of it (``camera``, by
default 60 % of each side of the frame), centred on the first box at frame 0. Every frame::

    crop_t           = frame_t[camera window at p_t]                    the camera image [ch, cw, 3]
    state, out       = tracker.step(state, crop_t)                      the DRASiW tracker, unchanged,
                                                                        in camera coordinates (driven by
                                                                        jwnn.track.stepper.Stepper, the
                                                                        crop its per-step hook)
    (i, j)           = (dx, -dy) of the best displacement, in pixels    (servo.shift_to_ij)
    v, omega         = servo((i, j), v, omega, eps)                     the paper's law
    p_{t+1}          = clamp(p_t + window_velocity(v, omega), frame)    the camera moves

so the tracker sees the target move by its own motion minus the camera's, exactly as on a robot.
The window is clamped to the frame (the clip is all there is of the world); ``eps = 0`` keeps
the camera fixed (the paper's FC case). Since the velocities sum the displacements, the window
speed is ``eps`` times the target's offset in the window: a proportional pointing controller with a
one-frame delay (stable for ``0 < eps < 2``; ``eps = 1`` re-centres a constant-speed target in
one frame).

Metrics (the paper's, plus the tracking metrics in frame coordinates):

- pointing error: distance of the prediction window (the tracker's box) centre from the camera
  window's centre, per frame (the paper's Fig. 3);
- failures: how many times the target (its true centre) leaves the camera window (frames where it
  is outside after being inside); ``frames_out`` counts the frames it is outside;
- window exits: how many times the true centre leaves the prediction window (the box grown by the
  search margin, where the 441 discriminators look: the paper's failure count for a fixed camera);
- frames at border: frames where the servo asked for a window beyond the frame (clamped; there
  the camera cannot follow and the pointing error grows);
- quality: mean best response (fraction of RAMs) over frames 1.., the paper's "classifiers" column;
- the tracker's SR, CE, TE, ... of :func:`jwnn.metrics.summarize` on the boxes in frame coordinates.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from tqdm.auto import tqdm

from jwnn import metrics, timing
from jwnn.clips.clip import Clip
from jwnn.track.config import TrackerConfig
from jwnn.track.stepper import Stepper, fetch
from jwnn.track.servo import servo, shift_to_ij, window_velocity

DEFAULT_CAMERA = 0.6  # camera window side as a fraction of the frame side
DEFAULT_EPS = 0.5
FOLLOW_OUTPUTS = frozenset({"mi_centre"})  # what the follower reads besides the box, shift and response


class FollowResult(NamedTuple):
    """Per-frame record of a simulated follower (numpy, frame axis first) and its metrics."""

    camera: np.ndarray  # [T, 4] camera window (x, y, w, h) in frame pixels (integer crop offsets)
    boxes: np.ndarray  # [T, 4] tracker box in frame pixels
    mi_centres: np.ndarray  # [T, 2] MI centre (config.retina.centre) in frame pixels
    pointing_error: np.ndarray  # [T] distance of the tracker box centre from the camera centre
    target_offset: np.ndarray  # [T] distance of the true centre from the camera centre (NaN: no truth)
    inside: np.ndarray  # [T] bool: the true centre lies inside the camera window (False: no truth)
    in_window: np.ndarray  # [T] bool: the true centre lies inside the prediction window
    at_border: np.ndarray  # [T] bool: the servo wanted the window beyond the frame (it was clamped)
    velocity: np.ndarray  # [T, 2] (v, omega) after the servo update of each frame
    response: np.ndarray  # [T] best response (fraction of RAMs); frame 0: 1 (trained on it)
    step_seconds: np.ndarray  # [T] time stepping each frame (frame 0: 0, it is not stepped), compile apart
    metrics: dict  # summary, see :func:`follow_metrics`
    config: TrackerConfig
    eps: float
    camera_size: tuple  # (w, h) pixels actually used
    failure: dict | None = None  # {"frame": i, "error": message} when frame i could not be read
    compile_seconds: float = 0.0  # building, initialising and compiling the step (jwnn.timing)


def camera_size(frame_shape, box, camera=DEFAULT_CAMERA, margin: float = 0.0) -> tuple[int, int]:
    """Camera window ``(w, h)`` in pixels for a frame ``(H, W)``.

    ``camera`` is a fraction in (0, 1] of each frame side or a ``(w, h)`` pair of pixels. The window
    is grown where needed to hold the first box plus ``margin`` pixels on every side (the tracker's
    search margin), and never exceeds the frame.
    """
    H, W = int(frame_shape[0]), int(frame_shape[1])
    if isinstance(camera, (int, float, np.floating, np.integer)) and not isinstance(camera, bool):
        c = float(camera)
        if not 0.0 < c <= 1.0:
            raise ValueError(f"camera as a number is a fraction (0, 1] of the frame side; got {camera!r}")
        cw, ch = c * W, c * H
    else:
        try:
            cw, ch = (float(v) for v in camera)
        except (TypeError, ValueError):
            raise TypeError(f"camera is a fraction (0, 1] or (w, h) pixels; got {camera!r}") from None
        if not (cw >= 1 and ch >= 1):
            raise ValueError(f"camera (w, h) must be at least 1 x 1 pixels; got {camera!r}")
    bw, bh = float(box[2]), float(box[3])
    cw = max(cw, bw + 2 * margin)
    ch = max(ch, bh + 2 * margin)
    return (int(min(W, round(cw))), int(min(H, round(ch))))


def _clamp_camera(p, size, frame_hw):
    """Top-left ``(x, y)`` float, kept so the window stays inside the frame."""
    W, H = frame_hw[1], frame_hw[0]
    return np.clip(p, 0.0, [max(W - size[0], 0), max(H - size[1], 0)])


def count_exits(flags: np.ndarray, valid: np.ndarray) -> int:
    """How many times ``flags`` (bool ``[T]``, e.g. target inside the camera) goes from True to False
    over the ``valid`` frames (bool ``[T]``; a start outside counts once): the follower's failures."""
    f = flags[valid]
    if f.size == 0:
        return 0
    prev = np.concatenate([[True], f[:-1]])
    return int(np.sum(prev & ~f))


def _check_eps(eps) -> float:
    try:
        eps = float(eps)
    except (TypeError, ValueError):
        raise TypeError(f"eps must be a number >= 0; got {eps!r}") from None
    if not (np.isfinite(eps) and eps >= 0):
        raise ValueError(f"eps must be a finite number >= 0; got {eps!r}")
    return eps


def follow(clip: Clip, config: TrackerConfig | None = None, camera=DEFAULT_CAMERA, eps: float = DEFAULT_EPS,
           progress: bool = True) -> FollowResult:
    """Simulate the follower over ``clip`` from its first box (see the module docstring).

    clip: any :class:`~jwnn.clips.Clip` with a valid first box (truth on later frames is only used
        for the metrics).
    config: the tracker's settings (default :meth:`TrackerConfig.paper`: the follower paper's tracker).
    camera: camera window as a fraction (0, 1] of each frame side or ``(w, h)`` pixels (grown to hold
        the first box plus the search margin).
    eps: servo gain >= 0 (0: fixed camera).

    A frame after frame 0 that cannot be read (:class:`~jwnn.errors.FrameError`) ends the run there:
    the result covers the frames before it and ``failure = {"frame": i, "error": ...}``.
    """
    config = config or TrackerConfig.paper()
    eps = _check_eps(eps)
    T = len(clip)
    frame_hw = np.array(clip.frame_shape, np.float64)  # (H, W)
    box0 = np.asarray(clip.first_box, np.float64)
    cell0 = max(1.0, max(box0[2], box0[3]) / config.retina.max_cells)
    margin_px = config.search.radius * config.search.stride * cell0
    size = camera_size(clip.frame_shape, box0, camera, margin_px)
    centre0 = box0[:2] + box0[2:] / 2
    p = _clamp_camera(centre0 - np.array(size, np.float64) / 2, size, frame_hw)

    def crop(i, p):
        x, y = int(round(p[0])), int(round(p[1]))
        return clip.frame(i)[y:y + size[1], x:x + size[0]], np.array([x, y], np.float64)

    img, off = crop(0, p)
    stepper = Stepper.start(config, img, box0 - np.r_[off, 0.0, 0.0], FOLLOW_OUTPUTS)
    cam = [np.r_[off, size]]
    border = [False]
    vel = [np.zeros(2)]
    v = omega = np.float32(0.0)
    cell = np.asarray(stepper.state.size, np.float64) / np.array(stepper.trk.retina, np.float64)  # (cy, cx) px per cell
    step_px = cell * config.search.stride

    def servo_on(last):
        """The servo law on a step's best displacement: the new (v, omega)."""
        shift_px = np.asarray(last.shift).astype(np.float64) * step_px  # (dy, dx) in pixels
        nv, no = servo(shift_to_ij(shift_px), v, omega, eps)
        return np.float32(nv), np.float32(no)

    def frame_for(i, last):  # the per-step hook: the camera moves on the last output, then sees frame i
        nonlocal p, v, omega
        if i > 1:
            v, omega = servo_on(last)
            vel.append(np.array([v, omega], np.float64))
        want = p + np.asarray(window_velocity(v, omega), np.float64)
        p = _clamp_camera(want, size, frame_hw)
        img, off = crop(i, p)
        border.append(bool(np.any(p != want)))
        cam.append(np.r_[off, size])
        return img

    bar = tqdm(total=T - 1, desc=f"follow {clip.name}", unit="frame", disable=not progress, leave=False)
    run = stepper.run(T, frame_for, bar)
    bar.close()
    failure = run.failure  # a frame that failed to crop added no camera; its servo step was the last one's
    if failure is None and len(run.outputs) > 1:  # the servo update after the last step
        v, omega = servo_on(run.outputs[-1])
        vel.append(np.array([v, omega], np.float64))
    outs = fetch(run.outputs)
    boxes = [o.box for o in outs]
    mis = [o.mi_centre for o in outs]
    resp = [1.0] + [float(o.response) for o in outs[1:]]
    secs = run.step_seconds
    if failure is not None:
        T = len(cam)
        clip = clip.subclip(0, T, name=clip.name)
    cam = np.stack(cam).astype(np.float64)  # [T, 4]
    local = np.stack(boxes).astype(np.float64)  # [T, 4] in camera coordinates
    boxes_f = local + np.c_[cam[:, :2], np.zeros((T, 2))]
    mis_f = np.stack(mis).astype(np.float64) + cam[:, :2]
    return _result(clip, config, eps, size, cam, boxes_f, mis_f, np.stack(vel), np.array(resp), np.array(secs),
                   margin_px, np.array(border))._replace(failure=failure, compile_seconds=stepper.compile_seconds)


def _result(clip, config, eps, size, cam, boxes, mis, vel, resp, secs, margin_px, border) -> FollowResult:
    cam_c = metrics.centre(cam)  # [T, 2]
    pointing = np.linalg.norm(metrics.centre(boxes) - cam_c, axis=1)
    valid = np.asarray(clip.valid, bool)
    truth_c = metrics.centre(np.where(valid[:, None], clip.boxes, np.nan))
    offset = np.linalg.norm(truth_c - cam_c, axis=1)
    with np.errstate(invalid="ignore"):
        inside = valid & np.all((truth_c >= cam[:, :2]) & (truth_c < cam[:, :2] + cam[:, 2:]), axis=1)
        lo, hi = boxes[:, :2] - margin_px, boxes[:, :2] + boxes[:, 2:] + margin_px
        in_window = valid & np.all((truth_c >= lo) & (truth_c < hi), axis=1)
    m = follow_metrics(pointing, offset, inside, in_window, valid, resp, secs)
    m["frames_at_border"] = int(border.sum())
    if valid.any():
        m["tracking"] = metrics.summarize(boxes, clip.boxes, valid, radius=metrics.SR_RADIUS, mi_centres=mis,
                                          seconds=secs)
    return FollowResult(cam, boxes, mis, pointing, offset, inside, in_window, border, vel, resp, secs, m, config,
                        eps, tuple(size))


def follow_metrics(pointing, offset, inside, in_window, valid, response, seconds) -> dict:
    """The follower's summary: pointing error (mean, median, max), failures, window exits, quality, fps."""
    pe = np.asarray(pointing, np.float64)
    n = len(pe)
    out = {
        "frames": int(n),
        "valid_frames": int(np.sum(valid)),
        "pointing_error": float(np.mean(pe)),
        "pointing_error_median": float(np.median(pe)),
        "pointing_error_max": float(np.max(pe)),
        "target_offset": float(np.nanmean(offset)) if np.any(valid) else float("nan"),
        "failures": count_exits(np.asarray(inside), np.asarray(valid)),
        "frames_out": int(np.sum(np.asarray(valid) & ~np.asarray(inside))),
        "window_exits": count_exits(np.asarray(in_window), np.asarray(valid)),
        "quality": float(np.mean(response[1:])) if n > 1 else float("nan"),
        "fps": timing.per_frame_fps(seconds),  # the one rule: frames stepped after the first / their seconds
    }
    return out


__all__ = ["FollowResult", "follow", "follow_metrics", "camera_size", "count_exits", "DEFAULT_CAMERA", "DEFAULT_EPS"]
