"""The forecast-error model of the closed-loop day (docs/replan.md "The weather model").

Per simulated day and window v a latent sky state g_v ~ N(0, 1); the observation is clear iff
g_v < a_v = Phi^-1(p_v), so P(clear) = p_v: the instance's p is the day-ahead (climatological)
chance. A forecast issued at time t for a window that opens at s_v > t sees

    y_v(t) = g_v + e_v + B_v(L / tau),    L = s_v - t (the lead time),

with B_v a standard Brownian motion in lead time, one path per window and day, and e_v ~ N(0, f) an
error no forecast resolves (f = `floor`): the error variance f + L / tau shrinks as the window comes
closer, and a later forecast knows everything an earlier one did (the earlier one is the later one
plus independent noise). The forecast's probability is the exact posterior, with s2 = f + L / tau,

    P(clear | y) = Phi((a_v - y / (1 + s2)) / sqrt(s2 / (1 + s2))),

so forecasts are calibrated: a plan's expected value under them equals its mean realised profit.
Windows are independent of each other (real clouds are not: a simplification, said in the docs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from ..instance import Instance
from .residual import DayClock


@dataclass(frozen=True)
class Weather:
    """Draws of the truth and of forecasts at fixed times, for `days` days of one instance.

    V = the instance's windows, flattened orbit by orbit; R = the forecast times."""

    clear: np.ndarray  # [D, V] bool, the truth
    times: np.ndarray  # [R] the forecast times on the day's clock, increasing
    forecast: np.ndarray  # [D, R, V] float64, P(clear) as forecast at times[r]; NaN where the window opened by then
    opens: np.ndarray  # [V] each window's opening on the day's clock

    @classmethod
    def draw(cls, inst: Instance, clock: DayClock, days: int, times, lead_scale: float, seed: int,
             floor: float = 0.0) -> Weather:
        """The truth and the forecasts at `times` (seconds on the day's clock) of `days` days;
        `lead_scale` = tau in seconds (lead tau adds error variance 1), `floor` = f."""
        p = np.concatenate([o.p for o in inst.orbits])
        opens = np.concatenate([clock.offsets[k] + o.start for k, o in enumerate(inst.orbits)])
        times = np.unique(np.asarray(times, dtype=np.float64))
        rng = np.random.default_rng(np.random.SeedSequence([seed, days, len(times)]))
        with np.errstate(divide="ignore"):
            a = ndtri(p)  # -inf for p = 0 (never clear), +inf for p = 1
        g = rng.standard_normal((days, p.size))
        lead = np.maximum(opens[None, :] - times[:, None], 0.0) / lead_scale  # [R, V], decreasing in r
        # The Brownian path at the leads, built from the shortest lead (the last time) outwards.
        steps = np.diff(lead[::-1], axis=0, prepend=0.0)[::-1]  # [R, V] variance added going back in time
        noise = np.cumsum((rng.standard_normal((days, *lead.shape)) * np.sqrt(steps))[:, ::-1], axis=1)[:, ::-1]
        y = g[:, None, :] + math.sqrt(floor) * rng.standard_normal((days, 1, p.size)) + noise
        s2 = floor + lead[None]
        with np.errstate(divide="ignore", invalid="ignore"):
            post = ndtr((a[None, None] - y / (1.0 + s2)) / np.sqrt(s2 / (1.0 + s2)))
        post = np.where(np.isfinite(a)[None, None], post, (a > 0)[None, None] * 1.0)  # p = 0 or 1 stays so
        forecast = np.where((opens[None, :] > times[:, None])[None], post, np.nan)
        return cls(clear=g < a[None], times=times, forecast=forecast, opens=opens)

    def at(self, t: float) -> np.ndarray:
        """[D, V] the forecast issued at time t (one of `times`); NaN for windows already open."""
        return self.forecast[:, int(np.searchsorted(self.times, t))]
