"""Re-planning as the day goes (docs/replan.md): fix what was executed, fold outcomes and forecasts
into the probabilities, re-solve the rest, check the whole day; and the closed-loop day that
measures what re-planning earns."""

from .files import FORECAST_FORMAT, OUTCOMES_FORMAT, load_forecast, load_outcomes
from .replan import Day, Replanned, ReplanRequest, replan_file, replan_many
from .residual import DayClock, Residual, fixed_prefix, known_instance, merge, residual

__all__ = ["FORECAST_FORMAT", "OUTCOMES_FORMAT", "Day", "DayClock", "ReplanRequest", "Replanned", "Residual", "fixed_prefix",
           "known_instance", "load_forecast", "load_outcomes", "merge", "replan_file", "replan_many", "residual"]
