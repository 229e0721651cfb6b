"""semx.scenes."""
