"""Exception types, one per kind of failure. The CLI turns each into one line and an exit code.

Bad input (exit code 2): :class:`ScenarioError`, :class:`GainsError`, :class:`UsageError`,
:class:`StorageError` (the output location: disk full, read-only, no permission).
A method that cannot deliver (exit code 1): :class:`DesignInfeasible`,
:class:`SimulationDiverged`, :class:`NotCertified`.
"""

from __future__ import annotations


class MjftcError(Exception):
    """Base class; ``exit_code`` is what the CLI returns for it."""

    exit_code = 2


class ScenarioError(MjftcError, ValueError):
    """A scenario file or value is invalid; the message names the field, the value, the fix."""


class GainsError(MjftcError, ValueError):
    """A gains file is missing, malformed, or does not fit the scenario."""


class UsageError(MjftcError, ValueError):
    """A command-line or API argument is invalid."""


class StorageError(MjftcError):
    """The output cannot be written (disk full, read-only, no permission); the message says
    what was kept and how to finish."""


class DesignInfeasible(MjftcError):
    """Observer-gain synthesis failed: a precondition, the solver, or the re-verification.

    ``reason``: "precondition", "infeasible" (proved), "solver" (undecided), "certificate",
    or None when not said.
    """

    exit_code = 1

    def __init__(self, message: str = "", *, reason: str | None = None):
        super().__init__(message)
        self.reason = reason


class SimulationDiverged(MjftcError):
    """A run left the configured bound or became non-finite.

    Attributes ``t``, ``mode`` (1-based) and ``state`` name where; ``result`` keeps what was
    computed up to then.
    """

    exit_code = 1

    def __init__(self, message: str, *, t=None, mode=None, state=None, result=None):
        super().__init__(message)
        self.t, self.mode, self.state, self.result = t, mode, state, result
