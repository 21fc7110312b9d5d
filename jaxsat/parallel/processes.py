"""Several processes, on one or many hosts, share one list of instance files.

Each process takes every P-th file starting at its id, solves its share on its own local devices
and writes its schedules into the common output folder; process 0 then rebuilds `summary.csv`
from every schedule file there. Instances do not talk to each other, so the processes only need to
agree at the start and to report at the end, and that is a few lines of text over one TCP
connection per peer (no JAX runtime across processes: XLA's distributed client aborts the whole
process when a peer or the coordinator goes away, and a scheduling run must never die that way).

The group protocol (`jaxsat-group/1`, one text line per message):

- process 0 listens at HOST:PORT; every peer connects and sends
  `jaxsat-group/1 hello INDEX COUNT RUN_DIGEST` (the digest of the instance contents in list order
  and of every setting that changes a schedule, `run_digest`);
- when all P - 1 peers have said hello (within the join timeout), process 0 answers each with
  `jaxsat-group/1 ok`, or with `jaxsat-group/1 refused REASON` to all of them when any peer's
  digest, count or index is wrong (then every process exits 2 with one line);
- a peer that has written its schedules sends `jaxsat-group/1 done N`; process 0, having written
  its own, waits for every peer's `done`. A peer whose connection closes first was lost: process 0
  still writes the summary of what is in the folder, and the run ends with PeerLost naming it (exit 3).

So a peer that never starts, one killed mid-run, a listener that is not a jaxsat process 0, and
processes given other files or settings each give one line and an exit code, never an abort.
docs/scale-out.md has the commands.
"""

from __future__ import annotations

import hashlib
import json
import select
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TypeVar

from ..errors import PeerLost

T = TypeVar("T")

PROTOCOL = "jaxsat-group/1"
BARRIER_TIMEOUT_S = 24 * 3600  # how long process 0 waits for the slowest peer to finish its share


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
    """A bad coordinator / process option, or a group that cannot start: (flag, message)."""

    def __init__(self, flag: str, message: str):
        self.flag = flag
        super().__init__(message)


@dataclass
class Connection:
    """This process' side of the group: process 0 holds one socket per peer, a peer one to process 0."""

    group: ProcessGroup
    peers: dict[int, socket.socket] = field(default_factory=dict)  # process 0: index -> socket
    coordinator: socket.socket | None = None  # a peer: its socket to process 0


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


def run_digest(instance_digests: Sequence[str], settings: dict) -> str:
    """What every process of a group must agree on: the instances (their content, in list order)
    and the settings that change a schedule (the caller leaves out layout-only ones)."""
    text = json.dumps({"instances": list(instance_digests), "settings": settings}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def join(group: ProcessGroup, digest: str, timeout_s: float = 60.0) -> Connection:
    """Start the group: process 0 listens and waits for every peer's hello, peers connect and wait
    for process 0's answer. A ProcessError (one line) for a peer that never joins, a listener that
    is not a jaxsat process 0, or processes that disagree on the files or settings."""
    conn = Connection(group)
    if not group.distributed or group.count == 1:
        return conn
    if group.index == 0:
        _host_group(conn, digest, timeout_s)
    else:
        _join_group(conn, digest, timeout_s)
    return conn


def _where(group: ProcessGroup) -> str:
    return f"process {group.index} of {group.count} at {group.coordinator}"


def _host_group(conn: Connection, digest: str, timeout_s: float) -> None:
    group = conn.group
    host, port = group.address
    try:
        listener = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((host, port))
        listener.listen(group.count)
    except OSError as e:
        raise ProcessError("--coordinator", f"process 0 cannot listen at {group.coordinator}: {e.strerror or e}") from None
    deadline = time.monotonic() + timeout_s
    problems: list[str] = []
    try:
        while len(conn.peers) < group.count - 1:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([listener], [], [], left)[0]:
                missing = sorted(set(range(1, group.count)) - set(conn.peers))
                raise ProcessError("--num-processes", f"{_where(group)}: process(es) {', '.join(map(str, missing))} "
                                   f"never joined within {timeout_s:g} s (--join-timeout); nothing was solved")
            sock, _ = listener.accept()
            hello = _read_line(sock, time.monotonic() + min(10.0, max(1.0, deadline - time.monotonic())))
            parts = (hello or "").split()
            if len(parts) != 5 or parts[:2] != [PROTOCOL, "hello"] or not parts[2].isdigit() or not parts[3].isdigit():
                sock.close()  # not one of ours (a port scanner, a stray client): ignore it
                continue
            index, count, their = int(parts[2]), int(parts[3]), parts[4]
            if count != group.count or not 0 < index < group.count or index in conn.peers:
                problems.append(f"process {index} says it is one of {count} (or that index is taken)")
            elif their != digest:
                problems.append(f"process {index} has other instance files or settings than process 0")
            conn.peers[index] = sock
    finally:
        listener.close()
    if problems:
        for sock in conn.peers.values():
            _send(sock, f"{PROTOCOL} refused {problems[0]}")
        close(conn)
        raise ProcessError("--coordinator", f"{_where(group)}: {problems[0]}; give every process the same files and "
                           "settings (only --process-id and --devices may differ)")
    for sock in conn.peers.values():
        _send(sock, f"{PROTOCOL} ok")


def _join_group(conn: Connection, digest: str, timeout_s: float) -> None:
    group = conn.group
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            sock = socket.create_connection(group.address, timeout=max(0.1, min(1.0, deadline - time.monotonic())))
            break
        except OSError as e:
            if time.monotonic() >= deadline:
                raise ProcessError("--coordinator", f"cannot join {group.coordinator} as process {group.index} of "
                                   f"{group.count}: no coordinator answered within {timeout_s:g} s "
                                   f"({e.strerror or e}); start process 0 there") from None
            time.sleep(0.25)
    if not _send(sock, f"{PROTOCOL} hello {group.index} {group.count} {digest}"):
        raise ProcessError("--coordinator", f"{_where(group)}: the listener there closed the connection: not a jaxsat process 0")
    answer = _read_line(sock, deadline)
    if answer == f"{PROTOCOL} ok":
        conn.coordinator = sock
        return
    sock.close()
    if answer is not None and answer.startswith(f"{PROTOCOL} refused "):
        raise ProcessError("--coordinator", f"{_where(group)}: process 0 refused the run: "
                           f"{answer.removeprefix(f'{PROTOCOL} refused ')}")
    said = "nothing" if not answer else repr(answer[:60])
    raise ProcessError("--coordinator", f"{_where(group)}: the listener there is not a jaxsat process 0 (it answered "
                       f"{said} within {timeout_s:g} s)")


def finish(conn: Connection, written: int) -> None:
    """The run's end: a peer tells process 0 it is done; process 0 waits for every peer. PeerLost
    names a peer whose connection closed before its `done` (or, for a peer, a lost process 0)."""
    group = conn.group
    if conn.coordinator is not None:
        if _closed(conn.coordinator) or not _send(conn.coordinator, f"{PROTOCOL} done {written}"):
            raise PeerLost(f"process 0 at {group.coordinator} was lost before this process finished; its "
                           f"{written} schedule(s) are written; re-run process 0's command for the summary")
        return
    waiting = dict(conn.peers)
    deadline = time.monotonic() + BARRIER_TIMEOUT_S
    lost = []
    while waiting:
        ready = select.select(list(waiting.values()), [], [], max(0.0, deadline - time.monotonic()))[0]
        if not ready:
            lost += sorted(waiting)
            break
        for index in [i for i, s in waiting.items() if s in ready]:
            line = _read_line(waiting[index], deadline)
            if line is None or not line.startswith(f"{PROTOCOL} done"):
                lost.append(index)
            del waiting[index]
    if lost:
        raise PeerLost(f"process(es) {', '.join(map(str, sorted(lost)))} of {group.count} were lost before they finished "
                       "their share (connection closed); the summary holds what was written; run the same commands "
                       "again for the rest")


def close(conn: Connection) -> None:
    for sock in [*conn.peers.values(), *([conn.coordinator] if conn.coordinator else [])]:
        try:
            sock.close()
        except OSError:
            pass
    conn.peers.clear()
    conn.coordinator = None


def share(items: Sequence[T], group: ProcessGroup) -> list[T]:
    """This process' items: every `count`-th starting at `index` (input order kept)."""
    return list(items[group.index :: group.count])


def _send(sock: socket.socket, line: str) -> bool:
    try:
        sock.sendall((line + "\n").encode())
        return True
    except OSError:
        return False


def _closed(sock: socket.socket) -> bool:
    """Whether the other end has gone (EOF or reset waiting): process 0 never sends before `done`."""
    try:
        if not select.select([sock], [], [], 0)[0]:
            return False
        sock.setblocking(False)
        return sock.recv(1, socket.MSG_PEEK) == b""
    except OSError:
        return True
    finally:
        try:
            sock.setblocking(True)
        except OSError:
            pass


def _read_line(sock: socket.socket, deadline: float, limit: int = 4096) -> str | None:
    """One line from `sock` before `deadline`; None if it closes, says nothing or sends no line."""
    data = b""
    while b"\n" not in data and len(data) < limit:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        try:
            sock.settimeout(left)
            chunk = sock.recv(limit)
        except OSError:
            return None
        if not chunk:
            return None
        data += chunk
    if b"\n" not in data:
        return None
    return data.split(b"\n", 1)[0].decode(errors="replace").strip()
