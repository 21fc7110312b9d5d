"""The attitude model behind imported setup times and slew energies.

The ONERA files give each target's position but no satellite ephemeris, so the slew between two
observations is estimated from the targets alone:

- the satellite flies at altitude h over the point midway between the two targets; with the targets
  d kilometres apart on the ground (great-circle distance), the line of sight turns by
  theta = 2 atan(d / 2h) (flat-Earth, which is within a few per cent for targets one pass apart);
- setup time = settle + theta / slew rate; slew energy = energy per degree * theta.

theta is a concave increasing function of a metric, so it is a metric itself, and adding a constant
settle time keeps the triangle inequality (a detour through a third target never saves time) — the
same property the generated sets have, tested in tests/test_eosp.py.

The defaults (`AttitudeModel()`) follow the published agility of Pleiades-HR (CNES/Airbus: about 60
degrees in 25 s, stabilisation included), i.e. 3 deg/s after a 5 s settle; the altitude, unless
given, is the one Kepler's third law gives for the orbital period (circular orbit), see `altitude_km`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EARTH_RADIUS_KM = 6371.0  # mean radius
EARTH_MU_KM3_S2 = 398600.4418  # gravitational parameter GM


@dataclass(frozen=True)
class AttitudeModel:
    altitude_km: float | None = None  # None: from the orbital period (the importer fills it in)
    slew_rate_deg_s: float = 3.0
    settle_s: float = 5.0
    energy_per_degree: float = 0.1


def altitude_km(period_s: float) -> float:
    """Altitude of a circular orbit with this period (Kepler's third law)."""
    semi_major = (EARTH_MU_KM3_S2 * (period_s / (2.0 * np.pi)) ** 2) ** (1.0 / 3.0)
    return float(semi_major - EARTH_RADIUS_KM)


def ground_distance_km(lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    """[W, W] great-circle distances between the W targets (haversine, float64)."""
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    dlat = lat[:, None] - lat[None, :]
    dlon = lon[:, None] - lon[None, :]
    h = np.sin(dlat / 2) ** 2 + np.cos(lat)[:, None] * np.cos(lat)[None, :] * np.sin(dlon / 2) ** 2
    return 2.0 * EARTH_RADIUS_KM * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))


def slew_degrees(lat_deg: np.ndarray, lon_deg: np.ndarray, altitude: float) -> np.ndarray:
    """[W, W] line-of-sight turn between every two targets, in degrees."""
    return np.degrees(2.0 * np.arctan(ground_distance_km(lat_deg, lon_deg) / (2.0 * altitude)))


def setup_and_energy(lat_deg: np.ndarray, lon_deg: np.ndarray, model: AttitudeModel) -> tuple[np.ndarray, np.ndarray]:
    """([W, W] setup seconds, [W, W] slew energy) between the targets, 0 on the diagonal.
    Setup times are rounded up to 0.01 s and energies to 0.001, so rounding never makes a slew
    cheaper than the model says."""
    if model.altitude_km is None:
        raise ValueError("the attitude model needs an altitude (AttitudeModel(altitude_km=...))")
    theta = slew_degrees(lat_deg, lon_deg, model.altitude_km)
    setup = np.ceil((model.settle_s + theta / model.slew_rate_deg_s) * 100.0) / 100.0
    energy = np.ceil(model.energy_per_degree * theta * 1000.0) / 1000.0
    np.fill_diagonal(setup, 0.0)
    np.fill_diagonal(energy, 0.0)
    return setup, energy
