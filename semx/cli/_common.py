"""What every command shares: the app, the consoles, and the error boundary."""

from __future__ import annotations

import functools
import os
import sys
from typing import Any, Callable, TypeVar

import typer
from rich.console import Console

from semx.errors import SemxError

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


def report_error(err: SemxError) -> None:
    """Print one line per problem to stderr, without markup or traceback."""
    for line in err.lines():
        print(line, file=sys.stderr)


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
        except Exception as err:  # noqa: BLE001 - the last resort, see the docstring
            if _is_cli_control(err) or os.environ.get(DEBUG_ENV):
                raise
            message = str(err).splitlines()[0] if str(err) else ""
            print(f"error: {type(err).__name__}: {message}", file=sys.stderr)
            print(f"(unexpected; run again with {DEBUG_ENV}=1 for the traceback)", file=sys.stderr)
            raise typer.Exit(1) from None

    return wrapper  # type: ignore[return-value]


def not_available(command: str, what: str) -> None:
    print(f"semx {command}: not available yet ({what}).", file=sys.stderr)
    raise typer.Exit(1)
