"""`jaxsat import-eosp` as a library call: read an ONERA file, build the instance, record where it
came from (provenance), validate it as any instance file is, and write it atomically."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from ..instance import decode_text, parse_instance, read_bytes
from ..provenance import package_version
from ..results.files import write_atomic
from .attitude import AttitudeModel
from .eosp import Budgets, ImportReport, eosp_instance, read_eosp


def import_eosp(file: Path, out: Path, name: str | None = None, profit: float | str = 1.0, period: float | None = None,
                attitude: AttitudeModel | None = None, budgets: Budgets | None = None,
                keep_zero_score: bool = False) -> ImportReport:
    """Write `file` (.pb) as a `jaxsat.instance.v1` file at `out`; returns what the import did."""
    budgets = budgets or Budgets()
    raw = read_bytes(file)  # once: the provenance hashes exactly what was parsed, and pipes work
    eosp = read_eosp(file, decode_text(file, raw))
    data, report = eosp_instance(eosp, name or file.name.removesuffix(".pb"), profit=profit, period=period,
                                 attitude=attitude or AttitudeModel(), budgets=budgets, keep_zero_score=keep_zero_score)
    data["provenance"] = {
        "importer": "jaxsat import-eosp",
        "source": file.name,
        "source_sha256": hashlib.sha256(raw).hexdigest(),
        "jaxsat": package_version("jaxsat"),
        "period_s": report.period_s,
        "attitude": dataclasses.asdict(report.attitude),
        "budgets": dataclasses.asdict(budgets),
        "profit": profit,
        "keep_zero_score": keep_zero_score,
    }
    parse_instance(data, str(out))  # what is written must load: validated before it is written
    write_atomic(out, json.dumps(data, separators=(",", ":"), allow_nan=False) + "\n")
    return report
