"""Versions and machine facts recorded in every result file."""

from __future__ import annotations

import os
import platform
from functools import lru_cache
from importlib import metadata


def package_version(dist: str) -> str:
    """An installed distribution's version, or "not installed"."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


@lru_cache(maxsize=1)
def runtime_info() -> dict:
    import jax

    return {
        "versions": {
            name: package_version(name) for name in ("jaxsat", "jax", "jaxlib", "numpy", "chex", "mctx")
        }
        | {"python": platform.python_version()},
        "devices": [str(d) for d in jax.devices()],
        "cpu_count": os.cpu_count(),
    }
