"""The ``semx`` command line. Each command lives in a small module that declares its options
and hands over to the library; only this package (and the report writer) prints."""

from __future__ import annotations

from semx.cli._common import app
from semx.cli import (  # noqa: F401  (each module registers its commands on `app`)
    ablate_cmd,
    doctor_cmd,
    eval_cmd,
    report_cmd,
    play_cmd,
    plugins_cmd,
    spec_cmd,
    train_cmd,
    validate_cmd,
)


def main() -> None:
    app()


__all__ = ["app", "main"]
