"""The few error types semx raises.

Every error a user can cause derives from :class:`SemxError`. The CLI catches it, prints its
``lines()`` to stderr and exits with :attr:`SemxError.exit_code`; nothing else is caught, so a
genuine bug still shows its traceback.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Iterable, Sequence


class SemxError(Exception):
    """Base of all user-facing semx errors."""

    exit_code = 2

    def lines(self) -> list[str]:
        """One line per problem, ready for stderr."""
        return [str(self)]


@dataclass(frozen=True)
class Problem:
    """One problem found in a spec: where it is and what is wrong."""

    source: str  # a file name, or "<spec>" for an in-memory spec
    path: str  # dotted field path, e.g. "agent.batch_size" or "reward.layers[0].params.n_max"
    message: str

    def __str__(self) -> str:
        loc = f"{self.path}: " if self.path else ""
        return f"{self.source}: {loc}{self.message}"


class SpecError(SemxError):
    """A run spec (or a plugin's params) failed validation. Holds every problem found."""

    def __init__(self, problems: Sequence[Problem]):
        self.problems = list(problems)
        super().__init__("; ".join(str(p) for p in self.problems))

    def lines(self) -> list[str]:
        return [str(p) for p in self.problems]


class PluginError(SemxError):
    """A plugin could not be found, imported, validated or did not honour its protocol."""

    def __init__(self, message: str, *, kind: str = "", name: str = "", origin: str = ""):
        self.kind, self.name, self.origin = kind, name, origin
        super().__init__(message)


class PluginNotFoundError(PluginError):
    """No installed plugin of this kind has this name."""


class SceneNotFoundError(SemxError):
    """A scene id, set or glob matched nothing in the catalogue."""


class CheckpointError(SemxError):
    """A checkpoint is missing, corrupt, or does not fit the spec."""


class RunError(SemxError):
    """A run folder is missing or not usable for the requested command."""


def did_you_mean(word: str, choices: Iterable[str], n: int = 3) -> str:
    """A ' (did you mean ...?)' hint, or '' when nothing is close."""
    close = difflib.get_close_matches(word, list(choices), n=n, cutoff=0.5)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"
