"""``python -m semx`` runs the command line."""

from semx.cli import main

main()
