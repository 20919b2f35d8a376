"""``HiobTracker``: the HIOB-style CNN tracker behind jwnn's tracker interface.

Per frame (after the first): ROI around the last box -> SROI ``s x s`` -> VGG16 conv4_3 + conv5_3
-> the selected channels ``[m, m, 2k]`` -> online CNN -> mask ``[m, m]`` -> candidates scored with
a summed-area table -> new box and confidence -> update rule -> (maybe) push the sample into the
FIFO and train the online CNN for ``update_steps`` steps on the padded batch.

On the first frame: feature selection (per layer) and the initial training of the online CNN.
Every random choice comes from one master ``seed``. Every array function is jit-compiled once per
shape (module-level jits, shared by every tracker with the same settings); the frame size only
touches the host-side crop. ``timings`` holds the seconds spent per stage.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, fields, replace
from functools import lru_cache, partial
from typing import Any, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

from jwnn.interface import as_box, check_box_in_frame, check_frame

from .candidates import pursue
from .online import gaussian_target, init_ocnn, make_trainer, ocnn_forward
from .roi import crop_resize, frame_to_grid, roi_square
from .selection import select_channels
from .strategies import UpdateRule, get_rule
from .vgg import VggParams, feature_size, load_vgg16, random_vgg_params, vgg_features


@dataclass(frozen=True)
class HiobConfig:
    """Settings; defaults from the HIOB paper (and its code where the paper is silent)."""

    s: int = 368  # SROI side; the mask side is s / 8 (46 at 368)
    roi_scale: float = 2.0  # ROI side = roi_scale * sqrt(w^2 + h^2)
    n_features: int = 384  # channels kept per layer (of 512)
    sel_steps: int = 50
    sel_lr: float = 1e-6
    sel_keep: float = 0.7  # dropout keep probability of the selection net
    sel_init_std: float = 1e-7
    hidden: int = 32  # first online conv: 9x9 x hidden
    k1: int = 9
    k2: int = 5
    init_std: float = 1e-7  # online CNN weight init (truncated normal)
    bias1: float = 0.1
    lr: float = 1e-5  # Adam, online CNN
    init_steps: int = 20
    init_min_loss: float = 5e-4
    update_steps: int = 2
    fifo: int = 10  # last updated samples kept (plus the initial one)
    sigma_init: float = 0.6  # Gaussian target std / box size, frame 1
    sigma_update: float = 0.8  # ... for updates
    n_candidates: int = 1000
    jitter: float = 10.0  # candidate centre std, frame pixels
    lower: float = 0.2  # mask values below are zeroed for scoring
    min_conf: float = 0.1  # below: keep the previous box, conf 0
    lost_factor: int = 2
    lost_spread: float = 5.0
    feature_scale: float = 1.0  # features are multiplied by this before the online CNN

    def __post_init__(self):
        for f in ("s", "n_features", "sel_steps", "hidden", "k1", "k2", "init_steps",
                  "update_steps", "fifo", "n_candidates", "lost_factor"):
            v = getattr(self, f)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"HiobConfig.{f} must be a positive integer; got {v!r}")
        if self.s < 16:
            raise ValueError(f"HiobConfig.s must be >= 16 (three 2x2 pools); got {self.s}")
        if self.k1 % 2 == 0 or self.k2 % 2 == 0:
            raise ValueError(f"online CNN kernels must be odd; got {self.k1} and {self.k2}")

    @property
    def m(self) -> int:
        return feature_size(self.s)


# A reduced configuration for tests and demos: small SROI and a random narrow VGG (vgg="tiny").
TINY: dict[str, Any] = dict(s=64, n_features=12, hidden=8, sel_steps=10, lr=3e-3, init_steps=30,
                            n_candidates=300, jitter=4.0, feature_scale=0.01, vgg="tiny")
TINY_WIDTHS = (8, 16, 16, 16, 16)


# ---- jit-compiled stages (module level: compiled once per shape, shared by all trackers) ----

@jax.jit
def all_features(vgg, sroi):
    """``[s, s, 3]`` uint8 -> (conv4_3 ``[m, m, C4]``, conv5_3 resized ``[m, m, C5]``)."""
    c4, c5 = vgg_features(vgg, sroi[None])
    return c4[0], c5[0]


@jax.jit
def _take(c4, c5, idx4, idx5, scale):
    """Selected channels of both layers, concatenated: ``[m, m, k4 + k5]``."""
    return jnp.concatenate([jnp.take(c4, idx4, axis=-1), jnp.take(c5, idx5, axis=-1)], -1) * scale


@jax.jit
def _selected_features(vgg, sroi, idx4, idx5, scale):
    c4, c5 = vgg_features(vgg, sroi[None])
    return _take(c4[0], c5[0], idx4, idx5, scale)


select_jit = jax.jit(select_channels, static_argnames=("k", "steps", "lr", "keep", "init_std"))
_forward = jax.jit(ocnn_forward)
pursue_jit = jax.jit(pursue, static_argnames=("n", "sigma", "lower", "min_conf", "lost_factor",
                                           "lost_spread"))
target_jit = jax.jit(gaussian_target, static_argnums=(0, 2))
_init_ocnn = jax.jit(init_ocnn, static_argnums=(1,),
                     static_argnames=("hidden", "k1", "k2", "init_std", "bias1"))


@partial(jax.jit, donate_argnums=(0, 1, 2))
def _push(xs, ts, valid, x, t, slot):
    return xs.at[slot].set(x), ts.at[slot].set(t), valid.at[slot].set(True)


@lru_cache(maxsize=1)
def imagenet_vgg() -> VggParams:
    """The ImageNet weights, read once per process (59 MB) and shared by every tracker."""
    return load_vgg16()


def resolve_vgg(spec, seed: int) -> VggParams:
    """The VGG16 parameters a tracker's ``vgg`` setting names: ``"imagenet"`` (the shared weights),
    ``"tiny"`` (random narrow layers from ``seed``, for tests) or given :class:`VggParams`."""
    if isinstance(spec, VggParams):
        return spec
    if spec == "imagenet":
        return imagenet_vgg()
    if spec == "tiny":
        return random_vgg_params(seed + 1_000_003, TINY_WIDTHS)
    raise ValueError(f"vgg must be 'imagenet', 'tiny' or VggParams; got {spec!r}")


@lru_cache(maxsize=None)
def _trainer(lr, max_steps, min_loss, update_steps):
    tr = make_trainer(lr, max_steps, min_loss, update_steps)
    return jax.jit(tr.init), jax.jit(tr.fit_initial), jax.jit(tr.fit_update)


# XLA's RngBitGenerator: the same numbers for the same seed, and on CPU it compiles in a fraction
# of threefry's time (seconds per random op at these shapes).
PRNG_IMPL = "rbg"

STAGES = ("init", "roi", "vgg", "ocnn", "candidates", "train")


class HiobTracker:
    """HIOB-style tracker: ``init(frame, box)`` then ``update(frame) -> box`` (jwnn.interface.Tracker).

    ``vgg``: ``"imagenet"`` (the real weights, see weights.py), ``"tiny"`` (a random narrow VGG
    from the master seed, for tests) or a :class:`VggParams`. ``strategy``: a preset name of
    strategies.py or an :class:`UpdateRule`. Other keywords are :class:`HiobConfig` fields.

    After each frame: ``conf`` (confidence), ``updated`` (bool); since the last ``init``:
    ``history`` (one dict per frame), ``timings`` (seconds per stage, see STAGES; ``init`` holds
    the whole first frame, compilation included when it is the first of its shapes) and ``frames``.
    """

    stages = STAGES
    config_type = HiobConfig
    label = "HIOB"  # in error messages

    def __init__(self, name: str = "hiob", *, strategy: Union[str, UpdateRule] = "hgc", seed: int = 0,
                 vgg: Union[str, VggParams] = "imagenet", config: Optional[HiobConfig] = None,
                 **settings):
        known = {f.name for f in fields(self.config_type)}
        bad = sorted(set(settings) - known)
        if bad:
            raise TypeError(f"unknown {self.label} setting(s) {bad}; known: {sorted(known)}")
        self.name = name
        self.config = replace(config or self.config_type(), **settings)
        self.rule = get_rule(strategy)
        self.seed = int(seed)
        self._vgg_spec = vgg
        self._vgg: Optional[VggParams] = None
        self.timings = {k: 0.0 for k in self.stages}
        self.frames = 0
        self.history: list[dict] = []

    # -- helpers (shared with the weightless-head tracker, a subclass) --
    def _vgg_params(self) -> VggParams:
        if self._vgg is None:
            self._vgg = resolve_vgg(self._vgg_spec, self.seed)
        return self._vgg

    def _tick(self, stage: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.timings[stage] += t1 - t0
        return t1

    def _begin_init(self, frame, box):
        """Check the first frame and box, reset the counters: ``(frame, box, start time)``."""
        frame = check_frame(frame)
        box = as_box(box)
        check_box_in_frame(box, frame.shape)
        self.timings = {k: 0.0 for k in self.stages}
        self.frames = 0
        return frame, box, time.perf_counter()

    def _end_init(self, box, t0: float, **record) -> None:
        """Frame 0 done: the box, the first history record (``record`` added to it), the init time."""
        self._box = box
        self._t = 0
        self._last_update = 0
        self.conf, self.updated = 1.0, True
        self.history = [dict(t=0, conf=1.0, updated=True, lost=False, kept=False, **record)]
        self._tick("init", t0)
        self.frames += 1

    def _begin_update(self, frame):
        """Check the frame (and that ``init`` ran), next time step: ``(frame, start time)``."""
        if not hasattr(self, "_box"):
            raise RuntimeError(f"{type(self).__name__}.update called before init")
        frame = check_frame(frame)
        self._t += 1
        return frame, time.perf_counter()

    def _pursue(self, mask, roi):
        """HIOB's candidate search on ``mask`` around the current box: ``(result, box, conf)``."""
        cfg = self.config
        res = pursue_jit(jax.random.fold_in(self._k_pursue, self._t), mask,
                         jnp.asarray(self._box, jnp.float32), jnp.asarray(roi, jnp.float32),
                         n=cfg.n_candidates, sigma=cfg.jitter, lower=cfg.lower, min_conf=cfg.min_conf,
                         lost_factor=cfg.lost_factor, lost_spread=cfg.lost_spread)
        return res, np.asarray(res.box, np.float64), float(res.conf)

    def _end_update(self, box, conf: float, updated: bool, res, **record) -> np.ndarray:
        """Frame done: keep the box, append its history record (``record`` added to it)."""
        self._box = box
        self.conf, self.updated = conf, updated
        self.history.append(dict(t=self._t, conf=conf, updated=updated, lost=bool(res.lost), kept=bool(res.kept),
                                 **record))
        self.frames += 1
        return box.copy()

    def settings(self) -> dict:
        """The settings of this tracker (config, strategy, seed), for reports."""
        d = asdict(self.config)
        d.update(strategy=asdict(self.rule), seed=self.seed, name=self.name)
        return d

    # -- interface --
    def init(self, frame: np.ndarray, box) -> None:
        frame, box, t0 = self._begin_init(frame, box)
        cfg = self.config
        vgg = self._vgg_params()
        key = jax.random.key(self.seed, impl=PRNG_IMPL)
        k4, k5, k_net, self._k_pursue = jax.random.split(key, 4)
        m = cfg.m

        roi = roi_square(box, frame.shape, cfg.roi_scale)
        sroi = crop_resize(frame, roi, cfg.s)
        c4, c5 = all_features(vgg, sroi)
        for name, c in (("conv4_3", c4), ("conv5_3", c5)):
            if cfg.n_features > c.shape[-1]:
                raise ValueError(f"cannot keep {cfg.n_features} of {name}'s {c.shape[-1]} channels")
        target = target_jit(m, jnp.asarray(frame_to_grid(box, roi, m), jnp.float32), cfg.sigma_init)
        sel = dict(k=cfg.n_features, steps=cfg.sel_steps, lr=cfg.sel_lr, keep=cfg.sel_keep,
                   init_std=cfg.sel_init_std)
        self._idx4 = select_jit(k4, c4, target, **sel)
        self._idx5 = select_jit(k5, c5, target, **sel)
        self._scale = jnp.float32(cfg.feature_scale)
        x = _take(c4, c5, self._idx4, self._idx5, self._scale)  # [m, m, 2k]

        opt_init, fit_initial, self._fit_update = _trainer(cfg.lr, cfg.init_steps, cfg.init_min_loss,
                                                           cfg.update_steps)
        params = _init_ocnn(k_net, x.shape[-1], hidden=cfg.hidden, k1=cfg.k1, k2=cfg.k2,
                           init_std=cfg.init_std, bias1=cfg.bias1)
        params, opt_state, steps, loss = fit_initial(params, opt_init(params), x, target)
        self._params, self._opt = params, opt_state

        n_slots = 1 + cfg.fifo
        xs = jnp.zeros((n_slots,) + x.shape, jnp.float32)  # [1 + fifo, m, m, 2k] padded batch
        ts = jnp.zeros((n_slots, m, m), jnp.float32)
        valid = jnp.zeros((n_slots,), bool)
        self._xs, self._ts, self._valid = _push(xs, ts, valid, x, target, 0)
        jax.block_until_ready(self._xs)
        self._pushed = 0
        self._end_init(box, t0, init_steps=int(steps), init_loss=float(loss))

    def update(self, frame: np.ndarray) -> np.ndarray:
        frame, t0 = self._begin_update(frame)
        cfg = self.config
        m = cfg.m
        roi = roi_square(self._box, frame.shape, cfg.roi_scale)
        sroi = crop_resize(frame, roi, cfg.s)
        t0 = self._tick("roi", t0)
        x = jax.block_until_ready(_selected_features(self._vgg, sroi, self._idx4, self._idx5, self._scale))
        t0 = self._tick("vgg", t0)
        mask = jax.block_until_ready(_forward(self._params, x[None])[0])
        t0 = self._tick("ocnn", t0)
        res, box, conf = self._pursue(mask, roi)
        t0 = self._tick("candidates", t0)

        updated = self.rule.fires(conf, self._t - self._last_update)
        loss = None
        if updated:
            target = target_jit(m, jnp.asarray(frame_to_grid(box, roi, m), jnp.float32), cfg.sigma_update)
            slot = 1 + self._pushed % cfg.fifo
            self._pushed += 1
            self._xs, self._ts, self._valid = _push(self._xs, self._ts, self._valid, x, target, slot)
            self._params, self._opt, loss = self._fit_update(self._params, self._opt, self._xs,
                                                             self._ts, self._valid)
            loss = float(loss)
            self._last_update = self._t
            self._tick("train", t0)
        return self._end_update(box, conf, updated, res, loss=loss)

    def predict_mask(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The online CNN's mask ``[m, m]`` on ``frame`` around the current box, and the ROI used."""
        frame = check_frame(frame)
        roi = roi_square(self._box, frame.shape, self.config.roi_scale)
        x = _selected_features(self._vgg, crop_resize(frame, roi, self.config.s), self._idx4,
                               self._idx5, self._scale)
        return np.asarray(_forward(self._params, x[None])[0]), roi
