"""Jobs on threads ("lanes"), one per core, sharing a wall-clock budget: the proofs' enumerations
and CP-SAT attempts (bound/proof.py), which release the interpreter while they work, so that two
threads keep two cores busy."""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor


def run_on_lanes(order: Sequence[int], lanes: int, seconds: float | None, job, headroom: float = 1.0) -> None:
    """Run `job(i, limit)` for every i of `order`, in that order, on `lanes` threads. With `seconds`
    for them all, `limit` is `headroom` x the job's share of the lane time left (wall seconds left x
    lanes over the jobs waiting and running), at most the seconds left; a job that finds the time
    gone is skipped. Without, `limit` is None."""
    t0 = time.perf_counter()
    lock, state = threading.Lock(), {"waiting": len(order), "running": 0}

    def run(i: int) -> None:
        with lock:
            state["waiting"] -= 1
            left = None if seconds is None else seconds - (time.perf_counter() - t0)
            limit = None if left is None else min(left, headroom * left * lanes / (state["waiting"] + state["running"] + 1))
            state["running"] += 1
        try:
            if limit is None or limit > 0:
                job(i, limit)
        finally:
            with lock:
                state["running"] -= 1

    # two 1-worker CP-SAT solves on two cores take about half the time of one after the other
    # (9-30), where a second worker in one solve buys nothing there (the ten 9-30 files: 19.4 s with
    # two side by side, 16.7 s with one); the 9-40 enumerations take 3.5-3.8 s on two threads
    # against 6.0-6.7 s on one
    with ThreadPoolExecutor(max(1, min(lanes, len(order)))) as pool:
        list(pool.map(run, order))
