"""The progress line of a long solve: one self-overwriting status line on stderr."""

from __future__ import annotations

import sys
import time


class Progress:
    """Shown for runs longer than about 2 s; silent when stderr is not a terminal or with --quiet.
    Called by the engine (search chunks) and the ascent (sweeps) with keyword fields."""

    def __init__(self, enabled: bool, after: float = 2.0):
        self.enabled, self.after, self.clock, self.start, self.shown = enabled, after, time.perf_counter, time.perf_counter(), False

    def __call__(self, **k) -> None:
        if not self.enabled or self.clock() - self.start < self.after:
            return
        if "sweep" in k:
            line = f"ascent: sweep {k['sweep']}, {k['instances']} instance(s) improving, mean value {k['best']:.3f}, {k['elapsed']:.1f} s"
        else:
            rate = k["rollouts"] / max(k["elapsed"], 1e-9)
            limit = f"/{k['limit']:.1f}" if k.get("limit") is not None else ""
            line = (f"search: bucket {k['bucket']}/{k['buckets']}, {k['instances']} instance(s), {k['simulations']} simulations, "
                    f"mean best {k['best']:.3f}, {rate / 1e3:.0f}k rollouts/s, {k['elapsed']:.1f}{limit} s")
        print(f"\r\033[K{line}", end="", file=sys.stderr, flush=True)
        self.shown = True

    def close(self) -> None:
        if self.shown:
            print(file=sys.stderr)
