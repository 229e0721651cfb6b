"""What every command shares: the app, the consoles, and the error boundary."""

from __future__ import annotations

import functools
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


def handles_errors(fn: F) -> F:
    """Turn a SemxError raised by a command into its lines on stderr and a non-zero exit."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except SemxError as err:
            report_error(err)
            raise typer.Exit(err.exit_code) from None

    return wrapper  # type: ignore[return-value]


def not_available(command: str, what: str) -> None:
    print(f"semx {command}: not available yet ({what}).", file=sys.stderr)
    raise typer.Exit(1)
