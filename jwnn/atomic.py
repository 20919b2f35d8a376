"""Atomic output files: write a temporary file beside the target, then ``os.replace`` it in.

A run killed at any moment leaves each output either as it was or complete, never half written;
what can be left behind is a temporary file named ``.<stem>.<pid>.tmp<suffix>`` (the suffix is
kept, so writers that pick a format by extension still do), which :func:`remove_stale` clears.
"""
from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

__all__ = ["replacing", "write_text", "savefig", "remove_stale", "is_temporary"]

_TMP = ".tmp"


def _tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.stem}.{os.getpid()}{_TMP}{path.suffix}")


def is_temporary(path: str | os.PathLike) -> bool:
    """True for a temporary file of :func:`replacing` (``.<stem>.<pid>.tmp<suffix>``)."""
    name = Path(path).name
    return name.startswith(".") and (_TMP + Path(name).suffix) in name


@contextmanager
def replacing(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path``, on error it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with replacing(path) as tmp:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def savefig(fig, path: str | os.PathLike, **kwargs) -> Path:
    """``fig.savefig`` atomically (the format follows ``path``'s suffix)."""
    path = Path(path)
    with replacing(path) as tmp:
        fig.savefig(tmp, format=kwargs.pop("format", path.suffix.lstrip(".") or None), **kwargs)
    return path


def remove_stale(folder: str | os.PathLike) -> int:
    """Remove the temporary files a killed run left anywhere under ``folder``; returns how many."""
    n = 0
    for p in Path(folder).rglob(".*"):
        if p.is_file() and is_temporary(p):
            p.unlink(missing_ok=True)
            n += 1
    return n
