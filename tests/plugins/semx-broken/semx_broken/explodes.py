"""A plugin module whose import raises."""

raise RuntimeError("this plugin is broken on purpose")
