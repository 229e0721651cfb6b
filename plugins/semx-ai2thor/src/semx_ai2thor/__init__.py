"""AI2-THOR scenes for semx: the 120 FloorPlans behind the ``ai2thor`` scene plugin."""
