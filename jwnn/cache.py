"""JAX's persistent compilation cache, in the user's cache folder.

The first ``jwnn track`` of a frame size compiles the tracker's chunk (seconds to tens of seconds on
a CPU); with the cache on, XLA's executables are written to disk and a later process that compiles
the same program reads them back instead (and :mod:`jwnn.programs` keeps the traced programs in its
``programs/`` subfolder, so they are not traced again either). The ``jwnn`` command turns it on unless given
``--no-compile-cache`` (or ``JWNN_NO_COMPILE_CACHE=1``); from Python call :func:`enable` before the
first compilation. The folder is ``$JWNN_CACHE_DIR``, else ``$XDG_CACHE_HOME/jwnn/xla``, else
``~/.cache/jwnn/xla``; deleting it is always safe.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["default_dir", "enable", "enabled_dir", "wanted"]

MIN_COMPILE_SECONDS = 0.2  # programs compiled faster than this are not worth a file


def default_dir() -> Path:
    """Where the cache lives (module doc)."""
    if os.environ.get("JWNN_CACHE_DIR"):
        return Path(os.environ["JWNN_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "jwnn" / "xla"


def wanted() -> bool:
    """False when ``JWNN_NO_COMPILE_CACHE`` is set to anything but ``""`` or ``"0"``."""
    return os.environ.get("JWNN_NO_COMPILE_CACHE", "") in ("", "0")


def enable(path: str | os.PathLike | None = None) -> Path | None:
    """Turn JAX's persistent compilation cache on in ``path`` (default :func:`default_dir`); returns
    the folder, or None when it cannot be made (the cache is then left off: tracking works the same,
    it only compiles again)."""
    import jax

    folder = Path(path).expanduser() if path is not None else default_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def enabled_dir() -> Path | None:
    """The folder the cache writes to, or None when it is off."""
    import jax

    d = jax.config.jax_compilation_cache_dir
    return Path(d) if d else None
