"""Every bad input is one of these: the source (a file, or the command a flag belongs to), the
field in it (a JSON path, a TOML key, a flag, a line) and what is wrong, on one line.

The CLI prints `jaxsat: error: SOURCE: FIELD: MESSAGE` and exits 2 for any of them, having written
nothing: every check that can be made before work starts is made then.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: `file` (the source), `path` (the field in it) and `message`."""

    def __init__(self, file: str, path: str, message: str):
        self.file = file
        self.path = path
        self.message = message
        super().__init__(f"{file}: {path}: {message}")


class InstanceError(InputError):
    """A bad instance, schedule or importer input file (`path`: the JSON path or the line)."""


class ConfigError(InputError):
    """A bad settings or experiment TOML file (`path`: the dotted key)."""


class FlagError(InputError):
    """A bad command-line flag (`file`: "jaxsat COMMAND", `path`: the flag)."""


class OutputError(InputError):
    """An output path that cannot take what a command writes (`path`: the option naming it)."""


class PeerLost(RuntimeError):
    """A process of a multi-process run (or, seen from a peer, process 0) went away before the run
    ended (parallel/processes.py): one line, exit 3; what was finished stays written."""


__all__ = ["ConfigError", "FlagError", "InputError", "InstanceError", "OutputError", "PeerLost"]
