"""JAX's persistent compilation cache, on by default, so a second process skips recompiling."""

from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    """$JAXSAT_CACHE_DIR, else $XDG_CACHE_HOME/jaxsat/xla, else ~/.cache/jaxsat/xla."""
    if os.environ.get("JAXSAT_CACHE_DIR"):
        return Path(os.environ["JAXSAT_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "jaxsat" / "xla"


def enable_compilation_cache(path: Path | None = None) -> Path | None:
    """Point JAX's persistent cache at `path` (default: `default_cache_dir()`); returns it, or None
    if the folder cannot be created (then jaxsat simply compiles every time)."""
    import jax

    path = path or default_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    # Cache every executable: the searches compile in seconds, not the minutes JAX's default expects.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    # JAX opens its cache once per process; reopen it so a second call with another folder (a
    # process running several commands, as the tests do) writes where it was told.
    from jax.experimental.compilation_cache import compilation_cache

    compilation_cache.reset_cache()
    return path
