"""Tracker names the harness knows -> factories, and whether each can run here.

Built in: ``drasiw`` (the DRASiW tracker; settings as a TrackerConfig or a dict), the OpenCV peers
``MIL``, ``KCF``, ``CSRT``, ``MOSSE``, ``MedianFlow`` (available when this cv2 build has them) and,
when :mod:`jwnn.baselines.hiob` imports, its presets ``hiob``, ``hiob-none``, ... (available when the
VGG16 weights are installed). Names are matched case-insensitively.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from jwnn.evaluate.adapters import OPENCV_TRACKERS, DrasiwAdapter, OpenCVAdapter, opencv_missing


@dataclass(frozen=True)
class TrackerSpec:
    """``factory(config, seed) -> tracker``; ``missing() -> None`` when it can run, else the reason."""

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


register(TrackerSpec("drasiw", _drasiw_factory, lambda: None, "drasiw", jax=True))
register(TrackerSpec(
    "drasiw-paper",
    lambda config=None, seed=0, name=None: _drasiw_factory(config, seed, name or "drasiw-paper", preset="paper"),
    lambda: None, "drasiw", jax=True,
))
for _kind in OPENCV_TRACKERS:
    register(TrackerSpec(
        _kind,
        (lambda k: lambda config=None, seed=0, name=None: OpenCVAdapter(k, name=name or k))(_kind),
        (lambda k: lambda: opencv_missing(k))(_kind),
        "opencv",
    ))

HIOB_IMPORT_ERROR: str | None = None
try:  # the HIOB-style baseline is optional (another module; its weights are an extra)
    from jwnn.baselines import hiob as _hiob

    def _hiob_missing() -> str | None:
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
    why = spec.missing()
    if why is not None:
        raise RuntimeError(f"tracker {spec.name} is not available: {why}")
    return spec.factory(config=config, seed=seed, name=spec.name)


def describe() -> str:
    """A table of names, families and availability (for ``jwnn eval --list``)."""
    lines = []
    for n, why in availability().items():
        fam = _REGISTRY[n.lower()].family
        lines.append(f"{n:12s} {fam:7s} {'available' if why is None else 'missing: ' + why}")
    if HIOB_IMPORT_ERROR:
        lines.append(f"{'hiob*':12s} {'hiob':7s} missing: {HIOB_IMPORT_ERROR}")
    return "\n".join(lines)
