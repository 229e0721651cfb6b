"""``python -m semx.cli``: the same as the ``semx`` command."""

from semx.cli import main

if __name__ == "__main__":
    main()
