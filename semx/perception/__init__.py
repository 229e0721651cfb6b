"""semx.perception."""
