"""``openai``: any OpenAI-compatible Chat Completions server scores the view.

GPT-4o by default; through ``base_url`` also a local vLLM, Ollama or LM Studio server. The frame
goes as a base64 data URL (PNG or JPEG, encoded with OpenCV) next to the prompt. The reply must
be one JSON object ``{"score": number in [-1, 1], "reason": string}``, possibly inside a fenced
```json block; anything else is a counted failure, never a guessed score.

Retries are done here, not by the client (``max_retries=0`` there), so they are observable and
configurable: timeouts, connection errors, 429 and 5xx are retried up to ``max_retries`` times
with exponential backoff, waiting what ``retry-after-ms`` / ``retry-after`` ask for when given.
Other 4xx are not retried. ``query`` never raises: every outcome is a score or a
``VlmResult(ok=False, error=...)`` counted in :meth:`OpenAIBackend.stats`.

A budget (``max_queries`` and/or ``max_usd`` per run) makes later queries fail fast with
``error="budget"`` without sending anything. The counters it is checked against travel in
checkpoints (:meth:`OpenAIBackend.state_dict`), so a resumed run keeps what it already spent.
With ``N`` env workers each worker's backend keeps to its share (:func:`budget_share`), so the
run's total stays within the budget.

The API key is read from the environment variable named by ``api_key_env`` and handed to the
client only; it is never stored in params, results, stats, reprs or error strings.
"""

from __future__ import annotations

import base64
import email.utils
import json
import math
import os
import re
import time
from typing import Any, Literal, Mapping

import numpy as np
from pydantic import Field

from semx.config.base import PluginParams
from semx.errors import PluginError
from semx.protocols import PluginContext, VlmRequest, VlmResult
from semx.vlm.prompt import DEFAULT_PROMPT

#: a successful reply's ``reason`` is cut to this many characters
MAX_REASON_CHARS = 1000

_FENCE = re.compile(r"^```(?:json|JSON)?\s*\n?(.*?)\n?\s*```$", re.DOTALL)


class ReplyError(ValueError):
    """A reply that is not a usable score; ``kind`` is the failure class."""

    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)


def budget_share(max_queries: int | None, max_usd: float | None,
                 share: Any) -> tuple[int | None, float | None, str]:
    """This backend's part of a per-run budget, and how a message names it.

    With ``N`` env workers each worker has its own backend, and the host passes
    ``PluginContext.extras["budget_share"] = (i, N)``: worker ``i`` may spend ``1/N`` of
    ``max_usd`` and ``max_queries // N`` queries, the first ``max_queries % N`` workers one more,
    so that the run as a whole never spends more than its budget."""
    if not share:
        return max_queries, max_usd, ""
    i, n = int(share[0]), int(share[1])
    if n <= 1:
        return max_queries, max_usd, ""
    queries = None if max_queries is None else max_queries // n + (1 if i < max_queries % n else 0)
    usd = None if max_usd is None else max_usd / n
    return queries, usd, f" (env worker {i}'s share of {n})"


def parse_reply(text: str | None) -> tuple[float, str]:
    """``(score, reason)`` from a reply text, or :class:`ReplyError` ("malformed"/"range")."""
    if text is None or not text.strip():
        raise ReplyError("empty", "empty reply")
    body = text.strip()
    fenced = _FENCE.match(body)
    if fenced:
        body = fenced.group(1).strip()
    try:
        obj = json.loads(body)
    except json.JSONDecodeError as err:
        raise ReplyError("malformed", f"reply is not JSON: {err.msg}") from None
    if not isinstance(obj, dict) or "score" not in obj:
        raise ReplyError("malformed", 'reply is not an object with a "score"')
    score = obj["score"]
    if isinstance(score, bool) or not isinstance(score, (int, float)):
        raise ReplyError("malformed", f'"score" is not a number: {score!r}'[:120])
    score = float(score)
    if not math.isfinite(score) or not -1.0 <= score <= 1.0:
        raise ReplyError("range", f'"score" {score} is outside [-1, 1]')
    reason = obj.get("reason", "")
    if not isinstance(reason, str):
        reason = json.dumps(reason)
    return score, reason


def encode_image(rgb: np.ndarray, fmt: str = "png", jpeg_quality: int = 90) -> str:
    """A ``data:image/...;base64,...`` URL of an RGB uint8 image, encoded by OpenCV."""
    import cv2

    img = np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8)[..., :3][..., ::-1])  # RGB -> BGR
    if fmt == "png":
        ok, buf = cv2.imencode(".png", img)
    else:
        ok, buf = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), int(jpeg_quality)])
    if not ok:
        raise ValueError("OpenCV could not encode the image")
    mime = "image/png" if fmt == "png" else "image/jpeg"
    return f"data:{mime};base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def retry_after_s(headers: Any) -> float | None:
    """Seconds a 429/503 asks to wait: ``retry-after-ms``, then ``retry-after`` (seconds or date)."""
    if headers is None:
        return None
    try:
        ms = headers.get("retry-after-ms")
        if ms is not None:
            return max(0.0, float(ms) / 1000.0)
        ra = headers.get("retry-after")
        if ra is None:
            return None
        try:
            return max(0.0, float(ra))
        except ValueError:
            when = email.utils.parsedate_to_datetime(ra)
            return max(0.0, when.timestamp() - time.time())
    except (TypeError, ValueError):
        return None


class OpenAIBackend:
    """Chat Completions VLM backend with its own retries, accounting and budget."""

    class Params(PluginParams):
        model: str = Field("gpt-4o", min_length=1, description="Model name sent to the server.")
        base_url: str | None = Field(
            None,
            description="Server base URL, e.g. http://localhost:8000/v1 (vLLM), "
            "http://localhost:11434/v1 (Ollama), http://localhost:1234/v1 (LM Studio); "
            "null: api.openai.com.",
        )
        api_key_env: str | None = Field(
            "OPENAI_API_KEY",
            description="Name of the environment variable holding the API key; null sends a "
            "placeholder key (local servers, or replaying a cache offline).",
        )
        timeout_s: float = Field(30.0, gt=0.0, le=600.0, description="Timeout of one HTTP request, seconds.")
        max_retries: int = Field(3, ge=0, le=20, description="Retries after the first attempt (429, 5xx, timeouts).")
        backoff_s: float = Field(1.0, ge=0.0, le=60.0, description="Wait before the first retry, seconds.")
        backoff_multiplier: float = Field(2.0, ge=1.0, le=10.0, description="Each further retry waits this much longer.")
        backoff_max_s: float = Field(30.0, ge=0.0, le=600.0, description="Cap on one backoff wait, seconds.")
        respect_retry_after: bool = Field(True, description="Wait what a retry-after(-ms) header asks, when given.")
        max_retry_after_s: float = Field(
            60.0, ge=0.0, le=3600.0, description="Cap on a retry-after wait; longer asks are cut to this."
        )
        image_format: Literal["png", "jpeg"] = Field("png", description="Encoding of the image in the data URL.")
        jpeg_quality: int = Field(90, ge=1, le=100, description="JPEG quality (image_format: jpeg).")
        image_detail: Literal["low", "high", "auto"] | None = Field(
            None, description="OpenAI image `detail`; null omits it (the server's default)."
        )
        max_tokens: int = Field(150, ge=1, le=100_000, description="Cap on reply tokens.")
        temperature: float = Field(0.0, ge=0.0, le=2.0, description="Sampling temperature.")
        json_mode: bool = Field(
            False, description='Send response_format={"type": "json_object"} (if the server supports it).'
        )
        price_input_per_mtok: float = Field(2.5, ge=0.0, le=10_000.0, description="USD per 1M prompt tokens (gpt-4o list price).")
        price_output_per_mtok: float = Field(10.0, ge=0.0, le=10_000.0, description="USD per 1M completion tokens (gpt-4o list price).")
        max_queries: int | None = Field(None, ge=0, le=1_000_000_000, description="Budget: live queries per run; null: no limit.")
        max_usd: float | None = Field(None, ge=0.0, le=1_000_000.0, description="Budget: USD per run; null: no limit.")

    backend_name = "openai"

    def __init__(self, params: OpenAIBackend.Params, ctx: PluginContext | None = None):
        self.params = params
        self.model = params.model
        if params.api_key_env is None:
            key = "unused"
        else:
            key = os.environ.get(params.api_key_env, "")
            if not key:
                raise PluginError(
                    f"vlm backend 'openai': vlm.params.api_key_env: environment variable "
                    f"{params.api_key_env!r} is not set (set it, or api_key_env: null for a "
                    "server that needs no key)",
                    kind="vlm_backend",
                    name="openai",
                )
        from openai import OpenAI

        self._client = OpenAI(base_url=params.base_url, api_key=key, timeout=params.timeout_s, max_retries=0)
        self._scrub_words = [key] if key and key != "unused" else []
        self.last_retry_waits: list[float] = []
        self._c: dict[str, float] = {
            "queries": 0, "ok": 0, "failures": 0, "requests": 0, "retries": 0, "retry_wait_s": 0.0,
            "prompt_tokens": 0, "completion_tokens": 0, "cost_usd": 0.0, "latency_total_s": 0.0,
            "latency_max_s": 0.0, "live_queries": 0,
        }
        self._fail_kinds: dict[str, int] = {}
        self._max_queries, self._max_usd, self._share = budget_share(
            params.max_queries, params.max_usd, (ctx.extras if ctx is not None else {}).get("budget_share"))

    def __repr__(self) -> str:
        p = self.params
        return f"OpenAIBackend(model={p.model!r}, base_url={p.base_url!r}, api_key_env={p.api_key_env!r})"

    # protocol ------------------------------------------------------------------------------

    def reset(self, seed: int) -> None:
        """Stateless across episodes; the budget is per run and is not reset."""

    def stats(self) -> Mapping[str, float]:
        out = {k: float(v) for k, v in self._c.items()}
        n = self._c["live_queries"]
        out["latency_mean_s"] = self._c["latency_total_s"] / n if n else 0.0
        for kind, count in sorted(self._fail_kinds.items()):
            out[f"failures_{kind}"] = float(count)
        return out

    def state_dict(self) -> dict[str, Any]:
        """The per-run counters (budget, cost, failures) as primitives, for checkpoints."""
        return {"counters": {k: float(v) for k, v in self._c.items()}, "failure_kinds": dict(self._fail_kinds)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Continue the counters of a checkpoint, so a resumed run keeps its budget."""
        for k, v in dict(state.get("counters", {})).items():
            if k in self._c:
                self._c[k] = float(v)
        self._fail_kinds = {str(k): int(v) for k, v in dict(state.get("failure_kinds", {})).items()}

    def close(self) -> None:
        self._client.close()

    def query(self, request: VlmRequest) -> VlmResult:
        self._c["queries"] += 1
        try:
            return self._query(request)
        except Exception as err:  # noqa: BLE001 - query never raises; the failure is counted
            return self._fail("internal", f"{type(err).__name__}: {err}", 0.0)

    # internals -----------------------------------------------------------------------------

    def _scrub(self, text: str, limit: int = 300) -> str:
        from semx.vlm import scrub_text

        return scrub_text(text, self._scrub_words)[:limit]

    def _fail(self, kind: str, message: str, latency: float, retries: int = 0,
              pt: int = 0, ct: int = 0, cost: float = 0.0) -> VlmResult:
        self._c["failures"] += 1
        self._fail_kinds[kind] = self._fail_kinds.get(kind, 0) + 1
        return VlmResult(ok=False, error=kind, reason=self._scrub(message), latency_s=latency,
                         retries=retries, prompt_tokens=pt, completion_tokens=ct, cost_usd=cost)

    def _over_budget(self) -> str | None:
        if self._max_queries is not None and self._c["live_queries"] >= self._max_queries:
            return f"query budget of {self._max_queries}{self._share} used up"
        if self._max_usd is not None and self._c["cost_usd"] >= self._max_usd:
            return f"USD budget of {self._max_usd:g}{self._share} used up ({self._c['cost_usd']:.4f} spent)"
        return None

    def _messages(self, request: VlmRequest) -> list[dict[str, Any]]:
        image: dict[str, Any] = {"url": encode_image(request.image, self.params.image_format, self.params.jpeg_quality)}
        if self.params.image_detail is not None:
            image["detail"] = self.params.image_detail
        return [{
            "role": "user",
            "content": [
                {"type": "text", "text": request.prompt or DEFAULT_PROMPT},
                {"type": "image_url", "image_url": image},
            ],
        }]

    def _query(self, request: VlmRequest) -> VlmResult:
        over = self._over_budget()
        if over:
            return self._fail("budget", over, 0.0)
        p = self.params
        kwargs: dict[str, Any] = dict(
            model=p.model, messages=self._messages(request), max_tokens=p.max_tokens, temperature=p.temperature
        )
        if p.json_mode:
            kwargs["response_format"] = {"type": "json_object"}
        from semx.vlm import cancelled

        if cancelled():  # the run is stopping: nothing is sent, nothing counts against the budget
            return self._fail("interrupted", "not sent: the run is stopping", 0.0)
        self._c["live_queries"] += 1
        self.last_retry_waits = []
        start = time.monotonic()
        sent = self._send(kwargs, start)
        if isinstance(sent, VlmResult):
            return sent
        resp, attempt = sent
        latency = time.monotonic() - start
        self._account_latency(latency)
        return self._read_reply(resp, latency, attempt)

    def _send(self, kwargs: dict[str, Any], start: float) -> tuple[Any, int] | VlmResult:  # noqa: C901 - one except branch per failure kind of the HTTP API, each counted apart
        """Send the request, retrying what may pass on a later try; the reply and the retries it took, or the failure."""
        import openai

        from semx.vlm import RequestCancelled, call_interruptibly, wait_or_cancelled

        p = self.params
        attempt = 0
        while True:
            self._c["requests"] += 1
            kind, message, wait_hint = "", "", None
            try:
                # in a worker thread, so that a Ctrl-C does not wait for a stalled server
                return call_interruptibly(lambda: self._client.chat.completions.create(**kwargs)), attempt
            except RequestCancelled:
                # sent, reply abandoned: a live query (it may be billed; its cost is unknown, 0 here)
                return self._done_failure("interrupted", "stopped while waiting for the reply", start, attempt)
            except openai.APITimeoutError:
                kind, message = "timeout", f"no reply within {p.timeout_s} s"
            except openai.APIConnectionError as err:
                kind, message = "connection", f"connection failed: {err}"
            except openai.APIStatusError as err:
                code = int(err.status_code)
                kind, message = f"http_{code}", f"HTTP {code}: {err.message}"
                if code != 429 and code < 500:
                    return self._done_failure(kind, message, start, attempt)
                wait_hint = retry_after_s(getattr(err.response, "headers", None))
            except openai.APIError as err:  # a reply that is not Chat Completions
                return self._done_failure("protocol", f"{type(err).__name__}: {err}", start, attempt)
            if attempt >= p.max_retries:
                return self._done_failure(kind, message, start, attempt)
            wait = self._retry_wait(attempt, wait_hint)
            attempt += 1
            if wait_or_cancelled(wait):
                return self._done_failure(kind, f"{message}; no retry: the run is stopping", start, attempt)

    def _retry_wait(self, attempt: int, wait_hint: float | None) -> float:
        """The back-off before retry ``attempt + 1`` (the server's Retry-After where respected), counted."""
        p = self.params
        wait = min(p.backoff_max_s, p.backoff_s * p.backoff_multiplier ** attempt)
        if wait_hint is not None and p.respect_retry_after:
            wait = min(wait_hint, p.max_retry_after_s)
        self.last_retry_waits.append(wait)
        self._c["retry_wait_s"] += wait
        self._c["retries"] += 1
        return wait

    def _read_reply(self, resp: Any, latency: float, attempt: int) -> VlmResult:
        """Count the reply's tokens and cost, and read its score and reason (or why it has none)."""
        p = self.params
        usage = getattr(resp, "usage", None)
        pt = int(getattr(usage, "prompt_tokens", 0) or 0)
        ct = int(getattr(usage, "completion_tokens", 0) or 0)
        cost = pt * p.price_input_per_mtok / 1e6 + ct * p.price_output_per_mtok / 1e6
        self._c["prompt_tokens"] += pt
        self._c["completion_tokens"] += ct
        self._c["cost_usd"] += cost
        choices = getattr(resp, "choices", None) or []
        if not choices:
            return self._fail("malformed", "reply has no choices", latency, attempt, pt, ct, cost)
        choice = choices[0]
        msg = choice.message
        if getattr(msg, "refusal", None) or choice.finish_reason == "content_filter":
            return self._fail("refusal", f"model refused: {getattr(msg, 'refusal', '') or choice.finish_reason}",
                              latency, attempt, pt, ct, cost)
        try:
            score, reason = parse_reply(msg.content)
        except ReplyError as err:
            return self._fail(err.kind, str(err), latency, attempt, pt, ct, cost)
        self._c["ok"] += 1
        # a reply can echo the key (or a masked form of it): scrub it like a failure's message
        return VlmResult(ok=True, score=score, reason=self._scrub(reason, MAX_REASON_CHARS), latency_s=latency,
                         prompt_tokens=pt,
                         completion_tokens=ct, cost_usd=cost, retries=attempt)

    def _account_latency(self, latency: float) -> None:
        self._c["latency_total_s"] += latency
        self._c["latency_max_s"] = max(self._c["latency_max_s"], latency)

    def _done_failure(self, kind: str, message: str, start: float, attempt: int) -> VlmResult:
        latency = time.monotonic() - start
        self._account_latency(latency)
        return self._fail(kind, message, latency, attempt)


__all__ = ["OpenAIBackend", "encode_image", "parse_reply", "retry_after_s"]
