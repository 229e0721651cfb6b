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
        # bounded: a 1 MiB key, file name or message never comes back in full
        loc = f"{shorten(self.path, MAX_PATH_CHARS)}: " if self.path else ""
        return f"{shorten(self.source, MAX_PATH_CHARS, middle=True)}: {loc}{shorten(self.message, MAX_MESSAGE_CHARS)}"


class SpecError(SemxError):
    """A run spec (or a plugin's params) failed validation. Holds every problem found.

    :meth:`lines` shows at most :data:`MAX_PROBLEM_LINES` of them, then how many more there are.
    """

    def __init__(self, problems: Sequence[Problem]):
        self.problems = list(problems)
        super().__init__("; ".join(self.lines()))

    def lines(self) -> list[str]:
        shown = [str(p) for p in self.problems[:MAX_PROBLEM_LINES]]
        rest = len(self.problems) - len(shown)
        if rest > 0:
            source = self.problems[0].source
            shown.append(f"{shorten(source, MAX_PATH_CHARS, middle=True)}: ... and {rest} more problem"
                         f"{'s' if rest > 1 else ''}")
        return shown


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


#: at most this many problem lines are printed for one error
MAX_PROBLEM_LINES = 50
#: longer field paths and file names are cut in the middle or at the end when printed
MAX_PATH_CHARS = 200
#: longer messages are cut when printed
MAX_MESSAGE_CHARS = 1000


def shorten(text: str, limit: int, middle: bool = False) -> str:
    """``text`` cut to about ``limit`` characters, saying how much was left out."""
    text = str(text)
    if len(text) <= limit:
        return text
    cut = len(text) - limit
    if middle:
        head = limit // 2
        return f"{text[:head]}...({cut} characters)...{text[-(limit - head):]}"
    return f"{text[:limit]}...({cut} more characters)"


def did_you_mean(word: str, choices: Iterable[str], n: int = 3) -> str:
    """A ' (did you mean ...?)' hint, or '' when nothing is close (or the word is absurdly long)."""
    if len(word) > 200:
        return ""
    close = difflib.get_close_matches(word, list(choices), n=n, cutoff=0.5)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"
