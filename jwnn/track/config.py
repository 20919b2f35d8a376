"""The frozen configuration of the DRASiW tracker (hashable: one compiled step per config)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from jwnn.track.flat import FLAT, FLAT_NAME, NEW
from jwnn.track.parts import (CENTRES, MEMORIES, POLICIES, VOTES, Encoder, Mask, Memory, Recovery, Retina, Search,
                              Single, TwoClass)

__all__ = ["TrackerConfig", "Retina", "Encoder", "Memory", "TwoClass", "Single", "Search", "Recovery", "Mask",
           "FLAT", "KINDS", "PARTS", "PAPER", "PRESETS", "POLICIES", "CENTRES", "MEMORIES", "VOTES"]

PARTS = {"retina": Retina, "encoder": Encoder, "memory": Memory, "search": Search, "recovery": Recovery,
         "mask": Mask}
_DEFAULT_PART = {"retina": Retina(), "encoder": Encoder(), "search": Search(), "recovery": Recovery(), "mask": Mask(),
                 TwoClass.KIND: TwoClass(), Single.KIND: Single()}
_FIELDS = {kind: {f.name for f in dataclasses.fields(cls)} for kind, cls in {**PARTS, **MEMORIES}.items()}
# each part of _DEFAULT_PART -> the flat names of its fields (learn_threshold is both memories')
_NAMES = {owner: [n for n, (p, f) in FLAT.items() if p == ("memory" if owner in MEMORIES else owner)
                  and f in _FIELDS[owner]] for owner in _DEFAULT_PART}


def _owner(flat: str) -> str:
    """The key of :data:`_DEFAULT_PART` whose part holds the flat setting ``flat``."""
    part, fld = FLAT[flat]
    if part != "memory":
        return part
    return TwoClass.KIND if fld in _FIELDS[TwoClass.KIND] else Single.KIND


def _default(flat: str):
    part, fld = FLAT[flat]
    if fld is None:
        return TwoClass.KIND if flat == "memory" else True
    return getattr(_DEFAULT_PART[_owner(flat)], fld)


DEFAULTS = {flat: _default(flat) for flat in FLAT}  # the flat settings of TrackerConfig()


def _kind(flat: str) -> str:
    """A flat setting's kind for the settings grammar: int, float, bool, str, tuple (numbers) or ints."""
    if flat == "mask_bins":
        return "ints"
    part, fld = FLAT[flat]
    if fld is None:
        return "str" if flat == "memory" else "bool"
    cls = MEMORIES[_owner(flat)] if part == "memory" else PARTS[part]
    return next(f.type for f in dataclasses.fields(cls) if f.name == fld)


#: Each flat setting's kind (jwnn.settings reads values by it).
KINDS: dict[str, str] = {flat: _kind(flat) for flat in FLAT}


def _same(a, b) -> bool:
    """Equal and of one type (1 and 1.0 are written apart in JSON, so they hash apart)."""
    return type(a) is type(b) and a == b


def _expand(flat: dict, settings: dict) -> dict:
    """``flat`` (every flat setting) with ``settings`` applied: the parts given as objects first (a
    part's fields; ``recovery=None``: recovery off, as ``recover=False``), then ``dormant``, then the
    flat names."""
    flat = dict(flat)
    for part in PARTS:
        obj = settings.get(part)
        if part not in settings or (part == "memory" and isinstance(obj, str)):
            continue
        if part == "recovery":
            flat["recover"] = obj is not None
            if obj is None:  # recovery off, as recover=False: its settings are kept (dormant)
                continue
        elif part == "memory":
            if not isinstance(obj, (TwoClass, Single)):
                raise TypeError(f"TrackerConfig.memory must be a TwoClass, a Single or a kind "
                                f"{tuple(MEMORIES)}; got {obj!r}")
            flat["memory"] = obj.KIND
        if not isinstance(obj, PARTS[part]):
            raise TypeError(f"TrackerConfig.{part} must be a {PARTS[part].__name__}; got {obj!r}")
        flat.update({FLAT_NAME[part, f.name]: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    flat.update(dict(settings.get("dormant", ())))
    for key, value in settings.items():
        if key in PARTS and not (key == "memory" and isinstance(value, str)) or key == "dormant":
            continue
        if key not in FLAT:
            raise TypeError(f"TrackerConfig got an unknown setting {key!r}; the flat settings: {', '.join(FLAT)}; "
                            f"the parts: {', '.join(PARTS)}")
        flat[key] = value
    return flat


def _made(flat: dict) -> dict:
    """The parts of the flat settings ``flat``, and ``dormant``: the settings of a part that is off
    or of the other memory (checked by that part, read by nothing) that differ from its defaults,
    kept so that the flat dict and ``replace`` give them back as before the parts existed."""
    if flat["memory"] not in MEMORIES:
        raise ValueError(f"memory must be one of {tuple(MEMORIES)}; got {flat['memory']!r}")
    if not isinstance(flat["recover"], bool):
        raise TypeError(f"TrackerConfig.recover must be True or False; got {flat['recover']!r}")
    on = {"retina", "encoder", "search", "mask", flat["memory"]} | ({"recovery"} if flat["recover"] else set())
    made, dormant = {"recovery": None}, []
    for owner, default in _DEFAULT_PART.items():
        obj = type(default)(**{FLAT[n][1]: flat[n] for n in _NAMES[owner]})
        if owner in on:
            made["memory" if owner in MEMORIES else owner] = obj
        else:
            dormant += [(n, flat[n]) for n in _NAMES[owner]  # learn_threshold: the memory that is on has it
                        if n != "learn_threshold" and not _same(flat[n], DEFAULTS[n])]
    made["dormant"] = tuple(sorted(dormant, key=lambda item: _ORDER[item[0]]))
    return made


_ORDER = {name: i for i, name in enumerate(FLAT)}


@dataclass(frozen=True, init=False)
class TrackerConfig:
    """Settings of the DRASiW tracker: a few frozen parts (:mod:`jwnn.track.parts`), each checking its
    own fields.

    ``TrackerConfig()`` is the default tracker, chosen by measurement on real clips (docs/settings.md,
    experiments/ablation.py); ``TrackerConfig.paper()`` is the pizza-making papers' tracker exactly
    (one DRASiW memory, Gregor filter, n = 8, R = 10, a fixed box). Every setting beyond the papers'
    is a lever of the default that can be switched off: a number at its "off" value (velocity 0,
    coarse 0, box_fit 0, ...) or a part that is None (recovery).

    The parts (each documents its fields):

    - ``retina``: :class:`~jwnn.track.parts.Retina` (max_cells, samples, n, seed, completion, centre);
    - ``encoder``: :class:`~jwnn.track.parts.Encoder`, the binarisation filter (name, params);
    - ``memory``: :class:`~jwnn.track.parts.TwoClass` (an object and a surroundings memory: rate,
      surround_rate, surround, distractors, vote, eps, score_clip) or
      :class:`~jwnn.track.parts.Single` (the papers' DRASiW memory: policy, cap, init_repeats,
      threshold, counter_dtype), both with learn_threshold;
    - ``search``: :class:`~jwnn.track.parts.Search` (radius, stride, ties, the scale, aspect and
      coarse probes, velocity, subcell, box_fit and the box fit's fit_step, fit_floor, fit_pad,
      fit_contrast);
    - ``recovery``: :class:`~jwnn.track.parts.Recovery` (lost_threshold, reacquire, scan_tiles,
      scan_stride), or None: a lost target is not looked for;
    - ``mask``: :class:`~jwnn.track.parts.Mask` (the object mask, the segmenter's colour model, box_refit).

    Flat names: every field also has a flat name (:data:`~jwnn.track.flat.FLAT`: ``n``, ``radius``,
    ``filter``, ``filter_params``, ``memory="two_class"`` / ``"single"``, ``recover=True`` /
    ``False``, ``mask_cells``, ``mask_ring``, ...), the settings of the flat config this one
    replaced. ``TrackerConfig(**flat)``, :meth:`replace`, :meth:`paper` and the settings grammar
    (``--set n=6``) take them, mixed with parts given as objects (the flat names apply after the
    parts); :meth:`flat` / :meth:`to_dict` give them; ``config.n`` reads one (except ``memory``,
    which is the part: its kind is ``config.memory.KIND``).

    ``dormant`` holds the settings given for a part that is off (recovery with ``recover=False``) or
    for the other memory, where they differ from their defaults: read by nothing, kept so that the
    flat dict (and so the settings hash of a stored result) and a ``replace`` that switches the part
    back give them as before.
    """

    retina: Retina
    encoder: Encoder
    memory: TwoClass | Single
    search: Search
    recovery: Recovery | None
    mask: Mask
    dormant: tuple = ()

    def __init__(self, **settings):
        self._set(_expand(DEFAULTS, settings))

    def _set(self, flat: dict):
        for name, value in _made(flat).items():
            object.__setattr__(self, name, value)

    def __getattr__(self, name: str):
        """A flat setting read by its flat name (:data:`FLAT`)."""
        if name not in FLAT:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return self._value(name)

    def _value(self, flat: str):
        part, fld = FLAT[flat]
        if fld is None:
            return self.memory.KIND if flat == "memory" else self.recovery is not None
        obj = getattr(self, part)
        if obj is not None and fld in _FIELDS[obj.KIND if part == "memory" else part]:
            return getattr(obj, fld)
        return dict(self.dormant).get(flat, DEFAULTS[flat])

    @classmethod
    def paper(cls, **changes) -> "TrackerConfig":
        """The pizza-making papers' tracker, exactly: one DRASiW memory, Gregor filter, n = 8,
        R = 10, a 70-cell retina, forgetting with cap 8, a fixed box (``changes``: flat names or
        parts, override)."""
        return cls(**PAPER).replace(**changes)

    @property
    def preset(self) -> str | None:
        """``"paper"`` or ``"default"`` when this config is one of the presets, else None."""
        if self == TrackerConfig.paper():
            return "paper"
        return "default" if self == TrackerConfig() else None

    def replace(self, **changes) -> "TrackerConfig":
        """This config with ``changes``: flat names (``n=6``, ``memory="single"``, ``recover=False``) or
        parts (``retina=Retina(n=6)``, ``recovery=None``); the settings of a part switched off or
        of the other memory are kept (``dormant``), so switching back gives them again."""
        new = object.__new__(TrackerConfig)
        new._set(_expand(self.flat(), changes))
        return new

    def make_filter(self):
        return self.encoder.make()

    def retina_for(self, box_wh) -> tuple[int, int]:
        """Retina ``(h, w)`` in cells for a box of ``(w, h)`` pixels."""
        bw, bh = float(box_wh[0]), float(box_wh[1])
        cell = max(1.0, max(bw, bh) / self.retina.max_cells)
        return (max(1, int(round(bh / cell))), max(1, int(round(bw / cell))))

    def flat(self) -> dict:
        """Every flat setting (:data:`FLAT`, in its order) and its value."""
        return {name: self._value(name) for name in FLAT}

    def to_dict(self) -> dict:
        """The flat settings as JSON takes them (``filter_params`` a dict): the first 44 always (the
        settings of the flat config, so stored dicts and settings hashes stay), the later ones
        (:data:`~jwnn.track.flat.NEW`, once module constants) where they differ from their defaults."""
        d = self.flat()
        d["filter_params"] = dict(self.encoder.params)
        return {k: v for k, v in d.items() if k not in NEW or not _same(v, DEFAULTS[k])}

    @classmethod
    def from_dict(cls, d: dict) -> "TrackerConfig":
        """The config of a flat dict (:meth:`to_dict`, e.g. a ``metrics.json`` ``config`` or an eval
        result's ``settings``; JSON lists read as tuples)."""
        d = dict(d)
        unknown = set(d) - set(FLAT)
        if unknown:
            raise ValueError(f"unknown tracker settings {sorted(unknown)}; known: {sorted(FLAT)}")
        if isinstance(d.get("filter_params"), dict):
            d["filter_params"] = tuple(sorted(d["filter_params"].items()))
        for key in ("scales", "mask_bins"):
            if isinstance(d.get(key), list):
                d[key] = tuple(d[key])
        return cls(**d)


# The papers' tracker: every lever off (the values TrackerConfig had before the levers existed).
PAPER = dict(n=8, radius=10, stride=1, max_cells=70, cap=8, init_repeats=8, threshold=0, filter="gregor",
             filter_params=(), policy="forget", centre="plain", ties="first", samples=2, seed=0,
             completion="wrap", counter_dtype="uint8", memory="single", distractors=0, vote="hit",
             scales=(1.0,), aspect=0.0, velocity=0.0, coarse=0, learn_threshold=0.0, subcell=False, recover=False, box_refit=0.0, box_fit=0.0,
             mask_threshold=0.0, mask_cells=0)
PRESETS = ("default", "paper")
