"""What every command shares: the app, the consoles, and the error boundary."""

from __future__ import annotations

import errno
import functools
import os
import sys
from typing import Any, Callable, NoReturn, TypeVar

import typer
from rich.console import Console

from semx.errors import MAX_MESSAGE_CHARS, MAX_PATH_CHARS, MAX_PROBLEM_LINES, SemxError, shorten

app = typer.Typer(
    name="semx",
    help="Train and evaluate semantic exploration agents (layered reward, VLM queries, curriculum DDPG).",
    no_args_is_help=True,
    add_completion=False,
    # never print local variables in a traceback: they may hold API keys
    pretty_exceptions_show_locals=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

console = Console()
err_console = Console(stderr=True)

F = TypeVar("F", bound=Callable[..., Any])

#: the exit codes of every command (docs/reliability.md): 0 done; 1 an error (a bug, a full disk,
#: a non-finite loss, a failed trial); 2 bad input (a SemxError: nothing was trained); 3 done, but
#: the run's inputs were broken beyond the spec's limits (status ``degraded``); 130 / 143
#: stopped by SIGINT / SIGTERM
EXIT_DEGRADED = 3


def report_error(err: SemxError) -> None:
    """Print one line per problem to stderr, without markup or traceback; bounded: at most
    MAX_PROBLEM_LINES lines (then how many more), each cut to MAX_MESSAGE_CHARS and a bit."""
    lines = err.lines()
    for line in lines[: MAX_PROBLEM_LINES + 1]:
        print(shorten(" ".join(line.splitlines()), MAX_MESSAGE_CHARS + 2 * MAX_PATH_CHARS), file=sys.stderr)
    if len(lines) > MAX_PROBLEM_LINES + 1:
        print(f"... and {len(lines) - MAX_PROBLEM_LINES - 1} more lines", file=sys.stderr)


#: OS errors about a path the user gave, reported as ``path: reason`` with exit code 2 (others,
#: such as a folder that turned into a file mid-run, stay unexpected failures, exit code 1)
_PATH_ERRNOS = frozenset({errno.ENAMETOOLONG, errno.EACCES, errno.EPERM, errno.ELOOP})


def path_error(err: OSError) -> SemxError | None:
    """A :class:`SemxError` ``path: reason`` for an OS error about a user's path, else None."""
    if err.errno not in _PATH_ERRNOS or err.filename is None:
        return None
    reason = "file name too long" if err.errno == errno.ENAMETOOLONG else (err.strerror or str(err))
    return SemxError(f"{shorten(os.fsdecode(err.filename), MAX_PATH_CHARS, middle=True)}: {reason}")


DEBUG_ENV = "SEMX_DEBUG"


def _is_cli_control(err: BaseException) -> bool:
    """typer/click's own exits and usage errors, which must pass through untouched."""
    return type(err).__module__.split(".")[0] in ("typer", "click")


def handles_errors(fn: F) -> F:
    """The error boundary of every command.

    A :class:`SemxError` (bad input) becomes its lines on stderr and exit code 2. Anything else
    is a bug or an environment failure: one line on stderr and exit code 1, with the full
    traceback only when ``SEMX_DEBUG=1`` is set (tracebacks can show values a user did not
    mean to share).
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except SemxError as err:
            report_error(err)
            raise typer.Exit(err.exit_code) from None
        except OSError as err:
            bad_path = path_error(err)
            if bad_path is None or os.environ.get(DEBUG_ENV):
                raise_unexpected(err)
            report_error(bad_path)
            raise typer.Exit(bad_path.exit_code) from None
        except Exception as err:  # noqa: BLE001 - the last resort, see the docstring
            raise_unexpected(err)

    return wrapper  # type: ignore[return-value]


def raise_unexpected(err: Exception) -> NoReturn:
    """Re-raise ``err`` (CLI control, or SEMX_DEBUG set), else print one line and exit 1."""
    if _is_cli_control(err) or os.environ.get(DEBUG_ENV):
        raise err
    message = str(err).splitlines()[0] if str(err) else ""
    print(f"error: {type(err).__name__}: {shorten(message, MAX_MESSAGE_CHARS)}", file=sys.stderr)
    print(f"(unexpected; run again with {DEBUG_ENV}=1 for the traceback)", file=sys.stderr)
    raise typer.Exit(1) from None


def not_available(command: str, what: str) -> None:
    print(f"semx {command}: not available yet ({what}).", file=sys.stderr)
    raise typer.Exit(1)
