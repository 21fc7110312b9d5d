"""Cloud realisations: how a checked schedule's profit spreads around its expected value.

- `monte_carlo`: the draws (JAX, fixed chunks keyed by seed and chunk: same seed, same numbers);
- `report`: what `jaxsat simulate` prints and writes.
"""

from .monte_carlo import DRAW_CHUNK, Realisations, scheduled_observations, simulate
from .report import simulation_document, summary_lines

__all__ = ["DRAW_CHUNK", "Realisations", "scheduled_observations", "simulate", "simulation_document", "summary_lines"]
