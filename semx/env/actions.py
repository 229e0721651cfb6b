"""The env's actions: what a policy's output means, and the query mask (``env.mask_query``).

A continuous action is ``Box(-1, 1, (4,))`` whose argmax is executed; a discrete one an index
0..3. With ``env.mask_query`` on, the fourth action (VLM-Query) is unavailable in a phase where no
weighted layer reads what a query returns: a continuous action's argmax is then taken over the
first three values (the value of the fourth cannot win), a discrete 3 is an error, and
:func:`action_mask` is the mask that sb3-contrib's ``MaskablePPO`` reads (``env.action_masks()``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from semx.errors import SemxError
from semx.protocols import Action

QUERY = int(Action.QUERY)


def decode_action(space: Any, action: Any, query_masked: bool) -> Action:
    """The :class:`Action` that ``action`` (in ``space``'s format) executes."""
    if isinstance(space, spaces.Discrete):
        try:
            a = int(np.asarray(action).item())
        except (TypeError, ValueError):
            raise SemxError(f"action: expected an integer in 0..3, got {action!r}") from None
        if not 0 <= a < 4:
            raise SemxError(f"action: expected an integer in 0..3, got {a}")
        if a == QUERY and query_masked:
            raise SemxError("action: 3 (VLM-Query) is masked in this phase (env.mask_query; see action_masks())")
        return Action(a)
    arr = np.asarray(action, dtype=np.float32).reshape(-1)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise SemxError(f"action: expected 4 finite values, got shape {arr.shape}")
    return Action(int(np.argmax(arr[:QUERY] if query_masked else arr)))


def action_mask(query_masked: bool) -> np.ndarray:
    """Which of the four actions may be taken: all, or all but VLM-Query."""
    return np.array([True, True, True, not query_masked])


def executed_vector(action: np.ndarray, executed: int, low: float = -1.0) -> np.ndarray:
    """A continuous ``action`` as the env executed it: where the mask made the env execute
    another action than its argmax, the query's value set to ``low``, so that its argmax is the
    executed action (what the critic and the replay buffer must see)."""
    if int(np.argmax(action)) == executed:
        return action
    out = np.array(action, dtype=np.float32, copy=True)
    out[QUERY] = low
    return out
