"""Several processes, on one or many hosts, share one list of instance files (`jax.distributed`).

Each process joins JAX's distributed runtime (`jax.distributed.initialize`: a coordinator at
HOST:PORT, P processes, this one's id), takes every P-th file starting at its id, solves its share
on its own local devices and writes its schedules into the common output folder; when all have
arrived at a barrier, process 0 rebuilds `summary.csv` from every schedule file there. Instances do
not talk to each other, so nothing but that barrier crosses the network, and a file's schedule
depends only on the file, the settings and the seed: P processes write what one process writes
(tested on 127.0.0.1). docs/scale-out.md has the commands.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")

BARRIER_TIMEOUT_S = 3600  # how long a finished process waits for the slowest one


@dataclass(frozen=True)
class ProcessGroup:
    coordinator: str | None  # HOST:PORT, None for a single process
    count: int = 1
    index: int = 0

    @property
    def distributed(self) -> bool:
        return self.coordinator is not None

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) of the coordinator; brackets of an IPv6 host removed."""
        host, _, port = self.coordinator.rpartition(":")
        return host.strip("[]"), int(port)


class ProcessError(ValueError):
    """A bad coordinator / process option: (flag, message)."""

    def __init__(self, flag: str, message: str):
        self.flag = flag
        super().__init__(message)


def parse_group(coordinator: str | None, count: int | None, index: int | None) -> ProcessGroup:
    """Validate the three options together (all or none)."""
    given = [x is not None for x in (coordinator, count, index)]
    if not any(given):
        return ProcessGroup(None)
    if not all(given):
        missing = [f for f, g in zip(("--coordinator", "--num-processes", "--process-id"), given) if not g][0]
        raise ProcessError(missing, "--coordinator, --num-processes and --process-id go together")
    host, sep, port = coordinator.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ProcessError("--coordinator", f"expected HOST:PORT (e.g. 127.0.0.1:12355), got {coordinator!r}")
    if count < 1:
        raise ProcessError("--num-processes", f"must be >= 1, got {count}")
    if not 0 <= index < count:
        raise ProcessError("--process-id", f"must be in 0..{count - 1}, got {index}")
    return ProcessGroup(coordinator, count, index)


def join(group: ProcessGroup, timeout_s: int = 60) -> None:
    """Join the distributed runtime (before JAX's backend starts); a coordinator that cannot be
    reached within `timeout_s` is a ProcessError, not a hang."""
    if not group.distributed:
        return
    import jax

    # XLA's client aborts the whole process (SIGABRT) when the coordinator never answers, so reach
    # it with a plain socket first: a clear error instead of a crash. Process 0 hosts the service
    # and needs its port free.
    if group.index == 0:
        _check_port_free(group)
    else:
        _wait_for_coordinator(group, timeout_s)
    try:
        jax.distributed.initialize(
            coordinator_address=group.coordinator,
            num_processes=group.count,
            process_id=group.index,
            initialization_timeout=timeout_s,
        )
    except Exception as e:  # the runtime raises several kinds (XlaRuntimeError, RuntimeError, ValueError)
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ProcessError("--coordinator", f"cannot join {group.coordinator} as process {group.index} of "
                                            f"{group.count}: {first[:200]}") from None


def _check_port_free(group: ProcessGroup) -> None:
    import socket

    host, port = group.address
    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
    except OSError as e:
        raise ProcessError("--coordinator", f"process 0 cannot listen at {group.coordinator}: {e.strerror or e}") from None


def _wait_for_coordinator(group: ProcessGroup, timeout_s: float) -> None:
    import socket
    import time

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection(group.address, timeout=1.0):
                return
        except OSError as e:
            if time.monotonic() >= deadline:
                raise ProcessError("--coordinator", f"cannot join {group.coordinator} as process {group.index} of "
                                                    f"{group.count}: no coordinator answered within {timeout_s:g} s "
                                                    f"({e.strerror or e}); start process 0 there") from None
            time.sleep(0.25)


def share(items: Sequence[T], group: ProcessGroup) -> list[T]:
    """This process' items: every `count`-th starting at `index` (input order kept)."""
    return list(items[group.index :: group.count])


def barrier(group: ProcessGroup, name: str) -> None:
    """Wait until every process of the group has reached `name` (no-op for one process)."""
    if not group.distributed:
        return
    from jax._src import distributed

    distributed.global_state.client.wait_at_barrier(name, BARRIER_TIMEOUT_S * 1000)


def leave(group: ProcessGroup) -> None:
    if group.distributed:
        import jax

        jax.distributed.shutdown()
