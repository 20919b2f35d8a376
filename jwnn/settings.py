"""The text form of DRASiW tracker settings: one grammar for ``--set`` (``jwnn demo``, ``track``,
``follow`` and ``eval``), ``--sweep`` (``jwnn eval``) and :mod:`jwnn.evaluate.sweep`.

Items
-----
A setting is one command-line word, one of:

- ``key=value``: ``key`` is a flat :class:`~jwnn.track.TrackerConfig` setting (``n``, ``radius``,
  ``filter``, ``scales``, ``mask_ring``, ...: :data:`jwnn.track.flat.FLAT`, each a field of one of
  the config's parts), ``filter_params.NAME`` (one setting of the filter, e.g.
  ``filter_params.alpha=0.4``) or ``filter_params`` with a JSON object (all of the filter's
  settings, ``filter_params={}``: its defaults);
- a JSON object, ``{"n": 6, "filter_params": {"alpha": 0.4}}`` (the keys as above; e.g.
  ``TrackerConfig.to_dict()``, as in the ``config`` of a ``metrics.json`` or the ``settings`` of an
  eval result);
- a path ending in ``.json`` that holds such an object.

Items apply in order over a base config (the preset); a key given twice keeps the later value.

Values
------
- **Commas separate values, brackets make one tuple.** ``n=4,6,8`` is three values: a sweep, which
  only ``--sweep`` takes (``--set`` takes one value per key and says so). ``scales=[0.95,1,1.05]``
  is one value, a tuple; ``scales=[1],[0.95,1,1.05]`` sweeps two tuples. A tuple setting given a
  bare value holds that one value (``scales=1`` is ``(1.0,)``), so ``scales=0.95,1.05`` sweeps two
  one-scale settings.
- A value is read as its setting's type: whole numbers for int settings (``n``, ``radius``, ...),
  numbers for float settings, ``true`` / ``false`` (or ``1`` / ``0``) for bool settings, the text
  itself for text settings (``filter``, ``policy``, ...). Filter settings, whose types the filter
  checks, are read as ``true`` / ``false``, ``none``, a whole number, a number, a ``[...]`` tuple,
  else text. A value in double quotes is always text (JSON string rules) and may hold commas and
  brackets.

Filter settings: a ``filter`` other than the base's drops the base's ``filter_params`` (they belong
to the base's filter); the ``filter_params`` given with it are kept, whatever their order. A
``filter_params={...}`` item replaces them all first, then the ``filter_params.NAME`` items apply.

Functions: :func:`parse` (items -> changes, one value each), :func:`apply` (base + changes ->
TrackerConfig), :func:`config` (both), :func:`parse_grid` / :func:`expand` / :func:`sweep` (items ->
grid -> every ``(name, TrackerConfig)`` of its product), :func:`format_value` and
:func:`format_settings` (the inverse: ``config(format_settings(c, base), base) == c``).
Every problem is a :class:`~jwnn.errors.SettingsError` naming the option, the item and the key.
"""
from __future__ import annotations

import inspect
import itertools
import json
import re
from pathlib import Path
from typing import Iterable, Mapping

from jwnn.encode import ALIASES, FILTERS
from jwnn.errors import SettingsError
from jwnn.track.config import KINDS as _CONFIG_KINDS, TrackerConfig

__all__ = ["FIELDS", "known", "parse", "apply", "config", "parse_grid", "expand", "sweep", "tag",
           "read_value", "coerce", "format_value", "format_settings"]

FP = "filter_params"
#: Each flat TrackerConfig setting's kind (:data:`jwnn.track.config.KINDS`): ``int``, ``float``,
#: ``bool``, ``str``, ``tuple`` (numbers) or ``ints`` (a tuple of whole numbers).
FIELDS: dict[str, str] = dict(_CONFIG_KINDS)
KINDS = ("int", "float", "bool", "str", "tuple", "ints")
_INT = re.compile(r"[+-]?\d+")
_SPECIAL = set(',[]{}"=') | {" ", "\t", "\n"}


def known() -> str:
    """The known keys, for error messages."""
    return ", ".join(sorted(FIELDS)) + f", {FP}.NAME"


# ----------------------------------------------------------------------------- reading text
def _split(text: str, what: str) -> list[str]:
    """``text`` cut at the commas outside brackets, braces and double quotes."""
    parts, depth, quoted, start, i = [], 0, False, 0, 0
    while i < len(text):
        ch = text[i]
        if quoted:
            if ch == "\\":
                i += 1
            elif ch == '"':
                quoted = False
        elif ch == '"':
            quoted = True
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
            if depth < 0:
                raise SettingsError(f"{what}: a closing {ch!r} without its opening one")
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
        i += 1
    if quoted or depth:
        raise SettingsError(f"{what}: {'a quote' if quoted else 'a bracket'} is not closed")
    parts.append(text[start:])
    return [p.strip() for p in parts]


def _literal(text: str, what: str):
    """A filter setting's text read without a known type (module doc)."""
    if text.startswith('"'):
        try:
            v = json.loads(text)
        except json.JSONDecodeError as e:
            raise SettingsError(f"{what}: bad quoted text {text!r} ({e.msg})") from None
        if not isinstance(v, str):
            raise SettingsError(f"{what}: bad quoted text {text!r}")
        return v
    if text.startswith("["):
        if not text.endswith("]"):
            raise SettingsError(f"{what}: a tuple is [v1,v2,...]; got {text!r}")
        inner = text[1:-1].strip()
        if not inner:
            return ()
        parts = _split(inner, what)
        if any(p == "" for p in parts):
            raise SettingsError(f"{what}: an empty element in the tuple {text!r}")
        return tuple(_literal(p, what) for p in parts)
    if text.startswith("{"):
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise SettingsError(f"{what}: bad JSON object {text!r} ({e.msg})") from None
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    if _INT.fullmatch(text):
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


def read_value(key: str, text: str, what: str | None = None):
    """One value's text read as setting ``key``'s type (module doc), checked by :func:`coerce`."""
    what = what or f"{key}={text}"
    text = text.strip()
    if text == "":
        raise SettingsError(f"{what}: {key} has no value")
    if FIELDS.get(key) == "str" and not text.startswith('"'):
        return text
    return coerce(key, _literal(text, what), what)


# ----------------------------------------------------------------------------- types
def _plain(v):
    """A filter setting as a hashable value (JSON lists -> tuples)."""
    if isinstance(v, (list, tuple)):
        return tuple(_plain(x) for x in v)
    if isinstance(v, dict):
        raise TypeError("a filter setting cannot be an object")
    return v


def coerce(key: str, value, what: str | None = None):
    """``value`` as setting ``key`` holds it (ints for int settings, floats for float settings,
    tuples for tuples, a dict for ``filter_params``); a SettingsError names a value of another type."""
    what = what or key

    def bad(kind: str):
        return SettingsError(f"{what}: {key} takes {kind}; got {value!r}")

    if key == FP:
        if isinstance(value, (list, tuple)) and all(isinstance(p, (list, tuple)) and len(p) == 2 for p in value):
            value = dict(value)
        if not isinstance(value, Mapping):
            raise bad('a JSON object of filter settings, e.g. {"alpha": 0.4}')
        try:
            return {str(k): _plain(v) for k, v in value.items()}
        except TypeError as e:
            raise SettingsError(f"{what}: {e}") from None
    if key.startswith(FP + "."):
        try:
            return _plain(value)
        except TypeError as e:
            raise SettingsError(f"{what}: {e}") from None
    kind = FIELDS.get(key)
    if kind is None:
        raise SettingsError(f"{what}: bad tracker setting: unknown setting {key!r}; known: {known()}")
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise bad("true or false")
    if kind == "int":
        if isinstance(value, int) and not isinstance(value, bool):
            return int(value)
        raise bad("a whole number")
    if kind == "float":
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise bad("a number")
    if kind == "str":
        if isinstance(value, str):
            return value
        raise bad("text")
    if kind == "tuple":  # scales: numbers
        items = tuple(value) if isinstance(value, (list, tuple)) else (value,)
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in items):
            raise bad("numbers, e.g. [0.95,1,1.05]")
        return tuple(float(x) for x in items)
    if kind == "ints":  # mask_bins: whole numbers
        items = tuple(value) if isinstance(value, (list, tuple)) else (value,)
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in items):
            raise bad("whole numbers, e.g. [32,8,8]")
        return tuple(int(x) for x in items)
    raise AssertionError(f"TrackerConfig.{key} has an unknown kind {kind!r}")


# ----------------------------------------------------------------------------- items
def _object(obj, what: str) -> list[tuple[str, list]]:
    if not isinstance(obj, dict):
        raise SettingsError(f"{what}: settings JSON must be an object; got {type(obj).__name__}")
    return [(str(k), [coerce(str(k), v, what)], None) for k, v in obj.items()]


def _entries(items: Iterable, option: str) -> list[tuple[str, list, str | None]]:
    """Every item as ``(key, values, value text)`` (a JSON object or file gives one value per key)."""
    out = []
    for item in items or []:
        item = str(item)
        text = item.strip()
        if text.startswith("{"):
            try:
                obj = json.loads(text)
            except json.JSONDecodeError as e:
                raise SettingsError(f"{option}: bad JSON object: {e}") from None
            out += _object(obj, f"{option} JSON object")
            continue
        if "=" not in text:
            if text.endswith(".json"):  # a file: an OSError names it (the CLI prints one line)
                try:
                    obj = json.loads(Path(text).read_text())
                except json.JSONDecodeError as e:
                    raise SettingsError(f"{option} {text}: bad JSON: {e}") from None
                out += _object(obj, f"{option} {text}")
                continue
            raise SettingsError(f"{option}: a setting is key=value (or a JSON object or .json file); "
                                f"got {item!r}")
        key, text = (s.strip() for s in text.split("=", 1))
        what = f"{option} {key}={text}"
        if not key:
            raise SettingsError(f"{what}: no key before '='")
        if key != FP and key not in FIELDS and not (key.startswith(FP + ".") and len(key) > len(FP) + 1):
            raise SettingsError(f"{what}: bad tracker setting: unknown setting {key!r}; known: {known()}")
        parts = _split(text, what)
        if parts == [""]:
            raise SettingsError(f"{what}: {key} has no value")
        if "" in parts:
            raise SettingsError(f"{what}: an empty value between commas")
        out.append((key, [read_value(key, p, what) for p in parts], text))
    return out


def parse(items: Iterable, option: str = "--set") -> dict:
    """``["n=6", "filter=otsu", "filter_params.focus=0.4"]`` -> ``{"n": 6, "filter": "otsu",
    "filter_params.focus": 0.4}``: the changes to a base config, one value per key (a list of
    values is a sweep: a SettingsError says so)."""
    out = {}
    for key, values, text in _entries(items, option):
        if len(values) != 1:
            hint = (f"; a tuple is written in brackets: {key}=[{text}]" if FIELDS.get(key) in ("tuple", "ints")
                    else "")
            raise SettingsError(f"{option} {key}={text}: one value per setting; several values are a "
                                f"sweep (jwnn eval --sweep {key}={text}){hint}")
        out[key] = values[0]
    return out


def _filter_settings(name: str) -> list[str] | None:
    fn = FILTERS.get(ALIASES.get(name, name))
    if fn is None:
        return None
    return [p.name for p in inspect.signature(fn).parameters.values()
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


def apply(base: TrackerConfig, changes: Mapping, option: str = "--set") -> TrackerConfig:
    """``base`` with ``changes`` (from :func:`parse`, or written by hand with the same keys) applied
    under the filter rule of the module doc; a SettingsError names what is wrong."""
    changes = {k: coerce(k, v, f"{option} {k}") for k, v in changes.items()}
    plain = {k: v for k, v in changes.items() if k != FP and not k.startswith(FP + ".")}
    flt = plain.get("filter", base.encoder.name)
    if FP in changes:
        fp = dict(changes[FP])
    elif flt != base.encoder.name:
        fp = {}  # the base's filter settings belong to the base's filter
    else:
        fp = dict(base.encoder.params)
    fp.update({k.split(".", 1)[1]: v for k, v in changes.items() if k.startswith(FP + ".")})
    allowed = _filter_settings(flt)
    if allowed is not None:
        for k in fp:
            if k not in allowed:
                raise SettingsError(f"{option} {FP}.{k}: bad tracker setting: filter {flt!r} has no setting "
                                    f"{k!r}; its settings: {', '.join(allowed) or 'none'}")
    try:
        return base.replace(**plain, filter_params=tuple(sorted(fp.items())))
    except (TypeError, ValueError) as e:
        raise SettingsError(f"{option}: bad tracker setting: {e}") from None


def config(items: Iterable, base: TrackerConfig | None = None, option: str = "--set") -> TrackerConfig:
    """The TrackerConfig of ``items`` over ``base`` (default ``TrackerConfig()``)."""
    return apply(TrackerConfig() if base is None else base, parse(items, option), option)


def parse_grid(items, option: str = "--sweep") -> dict[str, list]:
    """``["n=6,8", "scales=[1],[0.95,1,1.05]"]`` -> ``{"n": [6, 8], "scales": [(1.0,), (0.95, 1.0, 1.05)]}``;
    a dict ``{key: value or [values]}`` of Python values is checked by :func:`coerce` (a list is
    several values, a tuple one)."""
    if isinstance(items, Mapping):
        grid = {}
        for k, v in items.items():
            vals = v if isinstance(v, list) else [v]
            if k not in FIELDS and k != FP and not k.startswith(FP + "."):
                raise SettingsError(f"{option} {k}: bad tracker setting: unknown setting {k!r}; known: {known()}")
            grid[k] = [coerce(k, x, f"{option} {k}") for x in vals]
    else:
        grid = {k: v for k, v, _ in _entries(items, option)}
    for k, v in grid.items():
        if not v:
            raise SettingsError(f"{option} {k}: no values")
    return grid


def tag(setting: Mapping, prefix: str = "drasiw") -> str:
    """The results name of one setting of a sweep, e.g. ``drasiw@n=6,scales=[1.0]`` (its settings
    in this grammar)."""
    return prefix + "@" + ",".join(f"{k}={format_value(v)}" for k, v in setting.items())


def expand(base: TrackerConfig, grid: Mapping[str, list], prefix: str = "drasiw",
           option: str = "--sweep") -> list[tuple[str, TrackerConfig]]:
    """Every ``(name, config)`` of the product of ``grid`` (from :func:`parse_grid`) over ``base``;
    an invalid combination is a SettingsError naming it."""
    keys = list(grid)
    out = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        s = dict(zip(keys, combo))
        name = tag(s, prefix)
        out.append((name, apply(base, s, f"{option} {name.split('@', 1)[1]}")))
    return out


def sweep(items, base: TrackerConfig | None = None, prefix: str = "drasiw",
          option: str = "--sweep") -> list[tuple[str, TrackerConfig]]:
    """``expand(base, parse_grid(items))``: every named TrackerConfig of a sweep."""
    return expand(TrackerConfig() if base is None else base, parse_grid(items, option), prefix, option)


# ----------------------------------------------------------------------------- writing text
def format_value(v) -> str:
    """The text of one value that :func:`read_value` reads back to it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "none"
    if isinstance(v, int):
        return str(int(v))
    if isinstance(v, float):
        return repr(float(v))
    if isinstance(v, str):
        bare = v and v == v.strip() and not (set(v) & _SPECIAL) and _literal(v, "") == v
        return v if bare else json.dumps(v)
    if isinstance(v, (tuple, list)):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return json.dumps(v, separators=(",", ":"))
    raise TypeError(f"no text form for {v!r} ({type(v).__name__})")


def format_settings(cfg: TrackerConfig, base: TrackerConfig | None = None) -> list[str]:
    """The ``key=value`` items that turn ``base`` (default ``TrackerConfig()``) into ``cfg``: the
    inverse of :func:`config`."""
    base = TrackerConfig() if base is None else base
    mine, theirs = cfg.flat(), base.flat()
    items = [f"{f}={format_value(mine[f])}" for f in FIELDS if f != FP and mine[f] != theirs[f]]
    fp = dict(cfg.encoder.params)
    inherited = {} if cfg.encoder.name != base.encoder.name else dict(base.encoder.params)
    if any(k not in fp for k in inherited):
        items.append(f"{FP}={{}}")
        inherited = {}
    items += [f"{FP}.{k}={format_value(v)}" for k, v in sorted(fp.items())
              if k not in inherited or inherited[k] != v]
    return items
