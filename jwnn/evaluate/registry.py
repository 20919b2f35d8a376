"""Tracker names the harness knows -> factories, and whether each can run here.

Built in: ``drasiw`` (the default DRASiW tracker; settings as a TrackerConfig or a dict), ``drasiw-paper``
(the papers' tracker, ``TrackerConfig.paper()``), the OpenCV peers
``MIL``, ``KCF``, ``CSRT``, ``MOSSE``, ``MedianFlow`` (available when this cv2 build has them),
``nano`` (NanoTrack through ``cv2.TrackerNano``; settings ``model_dir`` / ``backbone`` / ``neckhead``,
available when its two ONNX files are found with the right sha256: :mod:`jwnn.baselines.nanotrack`)
and, when :mod:`jwnn.baselines.hiob` imports, its presets ``hiob``, ``hiob-none``, ... (available
when the VGG16 weights are installed) and the weightless-head presets ``hiob-wnn`` (VGG16 conv4_3 +
conv5_3), ``hiob-wnn-conv3`` (VGG16 cut at conv3_3) and ``hiob-wnn-nano`` (NanoTrack's backbone,
available when its ONNX file is found). Names are matched case-insensitively.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

from jwnn.baselines import nanotrack
from jwnn.evaluate.adapters import OPENCV_TRACKERS, DrasiwAdapter, OpenCVAdapter, opencv_missing


@dataclass(frozen=True)
class TrackerSpec:
    """``factory(config, seed) -> tracker``; ``missing(config=None) -> None`` when it can run (with
    these settings), else the reason."""

    name: str
    factory: Callable[..., Any]
    missing: Callable[[], str | None]
    family: str  # "drasiw" | "opencv" | "hiob" | other
    jax: bool = False  # True: a pure JAX tracker the batch runner can vmap (only drasiw)


_REGISTRY: dict[str, TrackerSpec] = {}


def register(spec: TrackerSpec) -> None:
    """Add (or replace) a tracker name."""
    _REGISTRY[spec.name.lower()] = spec


def _drasiw_factory(config=None, seed: int = 0, name: str = "drasiw", preset: str = "default"):
    from jwnn.track import TrackerConfig

    if config is None:
        config = TrackerConfig.paper(seed=seed) if preset == "paper" else TrackerConfig(seed=seed)
    elif isinstance(config, dict):
        config = TrackerConfig.from_dict(config)
    return DrasiwAdapter(config, name=name)


def _nano_settings(config) -> dict:
    """NanoTrack's settings from the harness's ``config``: a mapping; anything else (the DRASiW
    TrackerConfig the harness hands every tracker of a run) is not for it."""
    return dict(config) if isinstance(config, Mapping) else {}


def _nano_factory(config=None, seed: int = 0, name: str = "nano"):
    settings = _nano_settings(config)
    return OpenCVAdapter("nano", name=name, seed=seed, factory=lambda: nanotrack.create(settings),
                         settings=nanotrack.describe_settings(settings))


register(TrackerSpec("drasiw", _drasiw_factory, lambda config=None: None, "drasiw", jax=True))
register(TrackerSpec(
    "drasiw-paper",
    lambda config=None, seed=0, name=None: _drasiw_factory(config, seed, name or "drasiw-paper", preset="paper"),
    lambda config=None: None, "drasiw", jax=True,
))
for _kind in OPENCV_TRACKERS:
    register(TrackerSpec(
        _kind,
        (lambda k: lambda config=None, seed=0, name=None: OpenCVAdapter(k, name=name or k, seed=seed))(_kind),
        (lambda k: lambda config=None: opencv_missing(k))(_kind),
        "opencv",
    ))
register(TrackerSpec("nano", _nano_factory, lambda config=None: nanotrack.missing(_nano_settings(config)), "opencv"))

HIOB_IMPORT_ERROR: str | None = None
try:  # the HIOB-style baseline is optional (another module; its weights are an extra)
    from jwnn.baselines import hiob as _hiob

    def _hiob_missing(config=None) -> str | None:
        if _hiob.weights_available():
            return None
        from jwnn.baselines.hiob.weights import INSTALL_HINT

        return "the VGG16 weights are not installed. " + " ".join(INSTALL_HINT.split())

    for _preset in _hiob.PRESETS:
        register(TrackerSpec(
            _preset,
            (lambda p: lambda config=None, seed=0, name=None: _hiob.make_hiob(p, seed=seed, **(config or {})))(_preset),
            _hiob_missing,
            "hiob",
        ))
    for _preset in _hiob.WNN_PRESETS:  # HIOB with a weightless head (VGG16, conv3_3 or NanoTrack features)
        register(TrackerSpec(
            _preset,
            (lambda p: lambda config=None, seed=0, name=None: _hiob.make_hiob_wnn(p, seed=seed, **(config or {})))(_preset),
            (lambda p: lambda config=None: _hiob.wnn_missing(p))(_preset),
            "hiob",
        ))
except Exception as e:  # noqa: BLE001 - any failure to import means: not available, say why
    HIOB_IMPORT_ERROR = f"jwnn.baselines.hiob does not import: {type(e).__name__}: {e}"


def names() -> list[str]:
    """Every registered tracker name (as spelled at registration)."""
    return [s.name for s in _REGISTRY.values()]


def get(name: str) -> TrackerSpec:
    """The spec of tracker ``name`` (case-insensitive); ValueError listing the known names."""
    spec = _REGISTRY.get(name.lower())
    if spec is None:
        extra = f" ({HIOB_IMPORT_ERROR})" if name.lower().startswith("hiob") and HIOB_IMPORT_ERROR else ""
        raise ValueError(f"unknown tracker {name!r}{extra}; known: {', '.join(names())}")
    return spec


def availability() -> dict[str, str | None]:
    """``{name: None if it can run here, else the reason}`` for every registered tracker."""
    out = {}
    for spec in _REGISTRY.values():
        try:
            out[spec.name] = spec.missing()
        except Exception as e:  # noqa: BLE001
            out[spec.name] = f"availability check failed: {type(e).__name__}: {e}"
    return out


def available() -> list[str]:
    """Names of the trackers that can run here."""
    return [n for n, why in availability().items() if why is None]


def make(name: str, config=None, seed: int = 0):
    """A fresh tracker object (``init`` / ``update``) for ``name``; RuntimeError when it can't run."""
    spec = get(name)
    why = spec.missing(config)
    if why is not None:
        raise RuntimeError(f"tracker {spec.name} is not available: {why}")
    return spec.factory(config=config, seed=seed, name=spec.name)


def describe() -> str:
    """A table of names, families and availability (for ``jwnn eval --list``); the contrib install
    instructions, when some tracker needs them, once below the table."""
    from jwnn.evaluate.adapters import contrib_hint

    hint = contrib_hint()
    lines, need_contrib = [], False
    for n, why in availability().items():
        fam = _REGISTRY[n.lower()].family
        if why is not None and hint in why:
            why, need_contrib = why.replace(hint, "see the contrib build below"), True
        lines.append(f"{n:12s} {fam:7s} {'available' if why is None else 'missing: ' + why}")
    if HIOB_IMPORT_ERROR:
        lines.append(f"{'hiob*':12s} {'hiob':7s} missing: {HIOB_IMPORT_ERROR}")
    if need_contrib:
        lines.append(f"\ncontrib build: {hint}")
    return "\n".join(lines)
