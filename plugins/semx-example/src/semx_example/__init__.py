"""An example semx plugin distribution (see semx's docs/plugins.md)."""
