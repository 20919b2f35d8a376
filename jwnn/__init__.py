"""jwnn: tracking deformable objects with weightless neural networks (WiSARD / DRASiW) in JAX.

The front door: the names a user needs, each imported on first use (PEP 562), so ``import jwnn``
itself stays light (no JAX, OpenCV or optional extra until a name is used; the ``jwnn`` command
imports this package first):

- :class:`TrackerConfig` (``jwnn.track.config``): the tracker's settings, ``TrackerConfig()`` the
  default, ``TrackerConfig.paper()`` the papers' tracker;
- :func:`track` and :func:`track_batch` (``jwnn.track.tracking``): a clip, or clips of one frame size
  and length, tracked from the first box into :class:`TrackResult`; :func:`summarize` its metrics;
- :func:`build` (``jwnn.track.tracker``): the tracker's pure ``init`` / ``step`` functions, with
  :class:`TrackerState` and :class:`StepOutput` (one frame's outputs);
- :func:`load_clip` (an OTB / DAVIS folder, a frame folder or a video) and :func:`make_dough_clip`
  (the built-in generated clip), from ``jwnn.clips``;
- ``evaluate``: the evaluation harness, the module :mod:`jwnn.evaluate` (``evaluate.run`` runs named
  trackers on clips and writes their results, ``evaluate.write_report`` the report; ``jwnn eval``
  from the command line).

``track`` is both a function and the subpackage :mod:`jwnn.track`: ``jwnn.track`` is that
subpackage, made callable as its :func:`~jwnn.track.track`, so ``jwnn.track(clip, config)`` works
whatever was imported first, and so do ``from jwnn.track import ...`` and ``import jwnn.track.mask``.
"""
import importlib
import inspect
import sys
import types

__version__ = "0.1.0"

#: Each exported name -> the module it is taken from (its public namespace).
_EXPORTS = {
    "TrackerConfig": "jwnn.track",
    "build": "jwnn.track",
    "track_batch": "jwnn.track",
    "summarize": "jwnn.track",
    "TrackResult": "jwnn.track",
    "TrackerState": "jwnn.track",
    "StepOutput": "jwnn.track",
    "load_clip": "jwnn.clips",
    "make_dough_clip": "jwnn.clips",
}
#: Exported names that are subpackages of jwnn: ``track`` (callable as its ``track`` function)
#: and ``evaluate``.
_SUBPACKAGES = ("track", "evaluate")

__all__ = ["TrackerConfig", "build", "track", "track_batch", "summarize", "TrackResult", "TrackerState",
           "StepOutput", "load_clip", "make_dough_clip", "evaluate", "__version__"]


class _CallableTrack(types.ModuleType):
    """The class of the module :mod:`jwnn.track`: calling it calls its ``track`` function."""

    def __call__(self, *args, **kwargs):
        return self.track(*args, **kwargs)

    @property
    def __signature__(self):
        return inspect.signature(self.track)


class _FrontDoor(types.ModuleType):
    """The class of this module: when the import system binds the subpackage ``jwnn.track`` here
    (it does so whoever imports it first), the subpackage becomes callable as :func:`track`."""

    def __setattr__(self, name, value):
        if name == "track" and type(value) is types.ModuleType and value.__name__ == "jwnn.track":
            value.__class__ = _CallableTrack
        super().__setattr__(name, value)


def __getattr__(name: str):
    if name in _SUBPACKAGES:
        return importlib.import_module(f"jwnn.{name}")  # the import system binds it here
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jwnn' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


sys.modules[__name__].__class__ = _FrontDoor
