"""The persistent caches a second process reads instead of redoing work: JAX's compilation cache
(XLA executables) and, beside it, jaxsat's cache of traced programs (`compile_traced`).

A warm XLA cache skips compiling, but not tracing: before the cache can be asked, each step is
traced from Python and lowered to StableHLO, and for the recreate step, the search step and the
bound that is most of a warm solve's "compile" seconds (about 1-2 s per step and bucket, docs/
BENCHMARKS.md §5). `compile_traced` stores the lowered program (`jax.export`) under a key of
everything that decides it, so a later process deserialises it and goes straight to the XLA cache.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

TRACED_FOLDER = "traced"  # beside JAX's entries in the cache folder
TRACE_CACHE_ENV = "JAXSAT_TRACE_CACHE"  # "0" turns the traced-program cache off (the tests do)

# JAX options that change what a trace produces (dtypes, random bits, precision): part of the key.
TRACING_OPTIONS = ("jax_enable_x64", "jax_threefry_partitionable", "jax_default_prng_impl", "jax_default_matmul_precision",
                   "jax_numpy_dtype_promotion", "jax_numpy_rank_promotion")
_traced_dir: Path | None = None  # set by enable_compilation_cache; None: trace every time
_source_digest: str | None = None


def default_cache_dir() -> Path:
    """$JAXSAT_CACHE_DIR, else $XDG_CACHE_HOME/jaxsat/xla, else ~/.cache/jaxsat/xla."""
    if os.environ.get("JAXSAT_CACHE_DIR"):
        return Path(os.environ["JAXSAT_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "jaxsat" / "xla"


def enable_compilation_cache(path: Path | None = None, traced: bool | None = None) -> Path | None:
    """Point JAX's persistent cache at `path` (default: `default_cache_dir()`) and keep traced
    programs in its `traced/` folder (unless `traced` is False, or None and $JAXSAT_TRACE_CACHE is
    "0"); returns the folder, or None if it cannot be created (then jaxsat simply compiles every
    time)."""
    import jax

    global _traced_dir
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
    if traced is None:
        traced = os.environ.get(TRACE_CACHE_ENV, "1") != "0"
    _traced_dir = path / TRACED_FOLDER if traced and _can_serialize() else None
    return path


def _can_serialize() -> bool:
    try:  # jax.export's serialisation needs the flatbuffers package (a dependency of jaxsat)
        import flatbuffers  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass(frozen=True)
class TracedExecutable:
    """A compiled program over the flat leaves of a function's arguments, called and answering
    with the function's own pytrees; `from_cache`: its program was read, not traced."""

    compiled: Any  # jax.stages.Compiled taking and returning lists of leaves
    out_tree: Any  # the function's output PyTreeDef
    from_cache: bool

    def __call__(self, *args):
        import jax

        return jax.tree.unflatten(self.out_tree, self.compiled(*jax.tree.leaves(args)))

    @property
    def out_info(self):
        """The outputs' ShapeDtypeStructs, in the function's output structure."""
        import jax

        return jax.tree.unflatten(self.out_tree, self.compiled.out_info)


def compile_traced(name: str, fn: Callable, *args, key: tuple = ()) -> TracedExecutable:
    """`jax.jit(fn).lower(*args).compile()`, with the traced program kept on disk when the cache is
    enabled. `args` are arrays or ShapeDtypeStructs (their shapes, dtypes and shardings are part of
    the key); `key` holds everything else `fn` closes over that changes its program (the caller's
    signature: lanes, configs, layout). The jaxsat sources, JAX's version and the devices are in
    the key too, so an edited checkout or another machine never reads a stale program."""
    import jax
    from jax import export

    leaves, in_tree = jax.tree.flatten(args)
    out_trees: list = []

    def flat(*xs):
        out_leaves, tree = jax.tree.flatten(fn(*jax.tree.unflatten(in_tree, xs)))
        out_trees.append(tree)
        return out_leaves

    if _traced_dir is None:
        lowered = jax.jit(flat).lower(*leaves)
        return TracedExecutable(lowered.compile(), out_trees[0], False)
    path = _traced_dir / f"{name}-{_key_digest(name, key, in_tree, leaves)}.jaxtrace"
    program = out_tree = None
    try:
        blob = pickle.loads(path.read_bytes())
        program, out_tree = export.deserialize(bytearray(blob["program"])), pickle.loads(blob["out_tree"])
    except Exception:  # absent, or unreadable in any way (a cut file, another format): trace it again, write it over
        program = None
    from_cache = program is not None
    if program is None:
        program = export.export(jax.jit(flat))(*leaves)
        out_tree = out_trees[0]
        _write_atomically(path, pickle.dumps({"program": program.serialize(), "out_tree": pickle.dumps(out_tree)}))
    return TracedExecutable(jax.jit(program.call).lower(*leaves).compile(), out_tree, from_cache)


def _key_digest(name: str, key: tuple, in_tree, leaves: list) -> str:
    import jax

    h = hashlib.sha256()
    devices = jax.devices()
    parts = [name, repr(key), str(in_tree), _sources(), _versions(), [getattr(jax.config, o, None) for o in TRACING_OPTIONS],
             [(d.platform, d.device_kind) for d in devices]]
    parts += [(tuple(x.shape), str(x.dtype), str(getattr(x, "sharding", None))) if hasattr(x, "shape") else repr(type(x))
              for x in leaves]
    for part in parts:
        data = repr(part).encode()
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:32]


def _versions() -> tuple:
    """The packages whose code a traced step runs (JAX traces through them)."""
    import chex
    import jax
    import jaxlib
    import numpy

    return jax.__version__, jaxlib.__version__, chex.__version__, numpy.__version__


def _sources() -> str:
    """SHA-256 of every jaxsat source file, once per process: a program traced from other code is
    never read back."""
    global _source_digest
    if _source_digest is None:
        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for file in sorted(root.rglob("*.py")):
            h.update(str(file.relative_to(root)).encode() + b"\0" + file.read_bytes())
        _source_digest = h.hexdigest()
    return _source_digest


def _write_atomically(path: Path, data: bytes) -> None:
    """A reader never sees half a file; a folder that cannot be written only costs the trace."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        pass
