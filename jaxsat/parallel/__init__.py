"""Every core and every host: device counts, the layout of a batched search over devices, and the
split of instance files over processes (a small TCP protocol of our own).

- `devices`: how many XLA devices (one host device per CPU core by default), fixed before JAX starts;
- `layout`: a bucket's search sharded over a `Mesh` — instances split, or one instance's rollout lanes;
- `lanes`: jobs on one thread per core within a shared wall-clock budget (the CP-SAT proofs);
- `processes`: the group of processes (join, agree on files and settings, report the end) and each
  process's share of the files.
"""

from .devices import DeviceError, available_cores, configure
from .layout import AXIS, Layout, choose_layout

__all__ = ["AXIS", "DeviceError", "Layout", "available_cores", "choose_layout", "configure"]
