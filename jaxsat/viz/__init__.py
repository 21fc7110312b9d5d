"""Pictures of schedules (needs matplotlib: `pip install 'jaxsat[plot]'`).

- `gantt`: one row per orbit — windows, chosen observations coloured by p, setup gaps, budget use;
- `histogram`: realised profit over Monte Carlo cloud draws;
- `bars`: % of best known per set (the experiment's figures).
"""

from .bars import plot_percent_bars
from .gantt import plot_gantt
from .histogram import plot_histogram

__all__ = ["plot_gantt", "plot_histogram", "plot_percent_bars"]
