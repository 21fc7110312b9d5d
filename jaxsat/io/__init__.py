"""Importers: other benchmark formats → `jaxsat.instance.v1` (the first stage of the data flow).

- `eosp`: ONERA's earth-observing-satellite benchmark (`.pb` plain text), one-shot requests;
- `attitude`: the slew model that turns target positions into setup times and slew energies;
- `import_eosp`: a file read, converted, stamped with its provenance and written.
"""

from .attitude import AttitudeModel, altitude_km, setup_and_energy
from .eosp import Budgets, EospFile, ImportReport, eosp_instance, read_eosp
from .import_eosp import import_eosp

__all__ = ["AttitudeModel", "Budgets", "EospFile", "ImportReport", "altitude_km", "eosp_instance", "import_eosp", "read_eosp", "setup_and_energy"]
