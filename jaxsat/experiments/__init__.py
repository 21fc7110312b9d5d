"""`jaxsat experiment`: the paper's protocol re-run from one config.

config (schema, validation, the sets) -> plan (cells, and which rows belong to which) -> run
(every cell, crash-isolated, resumable) -> tables (CSV, Markdown and the figures, from the rows).
"""

from .config import load_experiment, load_sets
from .plan import Cell, plan_cells
from .run import run_experiment

__all__ = ["Cell", "load_experiment", "load_sets", "plan_cells", "run_experiment"]
