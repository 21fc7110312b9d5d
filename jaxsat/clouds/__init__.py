"""Cloud realisations: how a checked schedule's profit spreads around its expected value."""

from .monte_carlo import DRAW_CHUNK, Realisations, scheduled_observations, simulate

__all__ = ["DRAW_CHUNK", "Realisations", "scheduled_observations", "simulate"]
