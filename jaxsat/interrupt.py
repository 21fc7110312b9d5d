"""Ctrl-C that is never lost: SIGINT as KeyboardInterrupt, delivered where Python can raise it.

Python's own handler raises KeyboardInterrupt in whatever frame the main thread is running. When
that frame is a garbage-collector callback or a finalizer (`__del__`), the interpreter prints
"Exception ignored in ..." and drops the exception: the program runs on as if no key had been
pressed. JAX registers such a callback (`_xla_gc_callback`) that runs on every collection: a
Ctrl-C 6 s into a solve was lost in 2 of 20 tries with a cold compile cache beside a CPU load
(the solve then ran on to its time limit). `install` (called by the `jaxsat` program, cli.run)
replaces the handler with one that raises as Python's does, except inside such a frame, where it
raises nothing and delivers the interrupt again a moment later, once the callback has returned.
A SIGINT ignored from the start (a background command of a script) stays ignored, as in Python.
"""

from __future__ import annotations

import _thread
import gc
import signal
import threading
from types import FrameType

# Seconds before an interrupt that arrived inside a callback is delivered again: a collection's
# callbacks take microseconds, so one retry nearly always lands outside them.
RETRY_SECONDS = 0.01


def in_finalizer(frame: FrameType | None) -> bool:
    """Whether `frame`, or a frame that called it, is a gc callback or a `__del__` method: a frame
    whose exceptions the interpreter drops."""
    callbacks = {getattr(cb, "__code__", None) for cb in gc.callbacks} - {None}
    while frame is not None:
        if frame.f_code in callbacks or frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def handler(signum: int, frame: FrameType | None) -> None:
    """SIGINT: KeyboardInterrupt here, or, inside a frame that would drop it, again in RETRY_SECONDS."""
    if in_finalizer(frame):
        retry = threading.Timer(RETRY_SECONDS, _thread.interrupt_main)
        retry.daemon = True
        retry.start()
        return
    raise KeyboardInterrupt


def install() -> None:
    """Use `handler` for SIGINT (main thread only, as signal.signal requires), unless SIGINT was
    ignored when the process started: a shell without job control starts its background commands
    so (`jaxsat solve ... &` in a script), and Python then keeps ignoring it, so that a Ctrl-C
    meant for the foreground does not stop them. jaxsat keeps that too."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        return
    signal.signal(signal.SIGINT, handler)


__all__ = ["handler", "in_finalizer", "install"]
