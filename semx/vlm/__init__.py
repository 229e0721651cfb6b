"""semx.vlm."""
