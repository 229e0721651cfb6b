"""The default semantic-evaluation prompt sent with the RGB frame on a VLM-Query action.

The paper prompts GPT-4o "with the current RGB image and a semantic evaluation prompt" that
"evaluates the desirability of different scenes for exploration" and returns a score in
[-1.0, +1.0] (Section 3.1.3); it does not print the prompt. :data:`DEFAULT_PROMPT` is semx's
wording of that request. It asks for one JSON object ``{"score": number in [-1, 1], "reason":
string}`` and nothing else, which :mod:`semx.vlm.openai_backend` parses and range-checks.
A spec overrides it with ``vlm.prompt``; the cache keys answers by the prompt's hash, so a
changed prompt never replays answers given to another.
"""

from __future__ import annotations

DEFAULT_PROMPT = """\
You are guiding a mobile robot that is exploring an unknown indoor environment. The image is \
the robot's current first-person camera view.

Rate how desirable it is for the robot to keep exploring in the direction it is facing:
- High (towards +1): the view shows open space, a doorway, a corridor or a new room ahead, or \
many objects and places worth seeing up close; moving this way is likely to reveal new parts \
of the environment.
- Neutral (around 0): some free space or a few objects, but little new information is likely.
- Low (towards -1): the view is blocked (a wall, a corner or furniture right ahead), empty, or \
shows nothing worth exploring.

Reply with exactly one JSON object and nothing else, in this form:
{"score": <a number from -1.0 to 1.0>, "reason": "<one short sentence>"}"""

__all__ = ["DEFAULT_PROMPT"]
