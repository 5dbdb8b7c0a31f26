"""Options of ``kneesea run --console``: where the console listens, and the one error it raises.

Examples
--------
>>> ConsoleOptions().host, ConsoleOptions().port
('127.0.0.1', 8765)
>>> ConsoleOptions(host="0.0.0.0")
Traceback (most recent call last):
...
kneesea.app.console.options.ConsoleError: --host 0.0.0.0 is not a loopback address: add --allow-remote to listen on it (plain HTTP; anyone who reaches it and learns the token can command the orthosis)
"""

from __future__ import annotations

from dataclasses import dataclass

from kneesea.app.console.security import is_loopback
from kneesea.model.validation import InputError

__all__ = ["DEFAULT_PORT", "NICE", "ConsoleError", "ConsoleOptions"]

DEFAULT_PORT = 8765
"""Port of the console unless ``--port`` says otherwise (0: any free port)."""

NICE = 10
"""Scheduling niceness a server process (the console's, Foxglove's) adds to its own (the
loop's process keeps 0): where the CPU is short, the control loop comes first."""


class ConsoleError(InputError):
    """The console cannot be started as asked (a refused input: nothing has moved).

    An :class:`~kneesea.model.validation.InputError`: one line, exit code 2
    (:mod:`kneesea.app.errors`).
    """


@dataclass(frozen=True)
class ConsoleOptions:
    """Where the console listens.

    Attributes
    ----------
    host
        Address to bind [127.0.0.1]; anything but loopback needs ``allow_remote``.
    port
        TCP port [8765]; 0 picks a free one (printed).
    allow_remote
        Permit a non-loopback ``host`` (the run warns; viewing then needs the token too).
    """

    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    allow_remote: bool = False

    def __post_init__(self) -> None:
        if not self.host or any(c.isspace() for c in self.host):
            raise ConsoleError(f"--host {self.host!r} is not an address")
        if isinstance(self.port, bool) or not isinstance(self.port, int):
            raise ConsoleError(f"--port {self.port!r} is not allowed: must be an integer")
        if not 0 <= self.port <= 65535:
            raise ConsoleError(f"--port {self.port} is not allowed: must lie in [0, 65535]")
        if not self.loopback and not self.allow_remote:
            raise ConsoleError(
                f"--host {self.host} is not a loopback address: add --allow-remote to listen "
                "on it (plain HTTP; anyone who reaches it and learns the token can command "
                "the orthosis)"
            )

    @property
    def loopback(self) -> bool:
        """True when only this machine can reach the console."""
        return is_loopback(self.host)
