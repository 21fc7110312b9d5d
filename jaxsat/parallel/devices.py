"""How many XLA devices a run uses, settled before JAX starts its backend.

On CPU, XLA normally makes one host device that spreads each operation over the cores with its own
threads; the search's operations are small, so that threading earns little (docs/BENCHMARKS.md).
One host device per core, each running its share of the batch, keeps every core busy instead.
JAX fixes the number of host devices when its backend starts (`jax_num_cpu_devices`), so the CLI
calls `configure` first thing. On GPU / TPU the devices are the accelerators JAX finds.
"""

from __future__ import annotations

import os

import jax


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask, e.g. under `taskset`)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def backend_started() -> bool:
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()


def _accelerator() -> bool:
    """Whether JAX would run on something other than the CPU (without starting the CPU backend)."""
    platforms = (jax.config.jax_platforms or os.environ.get("JAX_PLATFORMS") or "").lower()
    if platforms:
        return not platforms.startswith("cpu")
    try:
        import importlib.util

        return any(importlib.util.find_spec(m) is not None for m in ("jax_cuda12_plugin", "jax_cuda13_plugin", "libtpu"))
    except (ImportError, ValueError):
        return False


class DeviceError(ValueError):
    """A device count that cannot be had; the message says why and what exists."""


def configure(requested: int | None) -> int:
    """Settle the device count and return it. `requested` None: one host device per core (CPU) or
    every local accelerator; an int must be 1..that number. Called before the backend starts, it
    sets the CPU device count; afterwards (e.g. a second call in one process) it only checks that
    the request fits what the backend already has."""
    if requested is not None and requested < 1:
        raise DeviceError(f"must be >= 1, got {requested}")
    if not backend_started() and not _accelerator():
        cores = available_cores()
        if requested is not None and requested > cores:
            raise DeviceError(f"{requested} devices asked for, but this process may use {cores} CPU core(s)")
        jax.config.update("jax_num_cpu_devices", requested or cores)
    have = len(jax.local_devices())
    if requested is not None and requested > have:
        raise DeviceError(f"{requested} devices asked for, but JAX has {have} here ({jax.local_devices()[0].platform})")
    return requested or have


def resolve(requested: int | None) -> int:
    """The device count a solve uses: `requested`, or every local device JAX has (library use:
    whatever the backend was started with; the CLI starts it with one per core)."""
    return requested or len(jax.local_devices())
