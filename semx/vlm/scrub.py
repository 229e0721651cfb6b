"""Secrets out of VLM text: API keys and their fragments scrubbed from replies, reasons and errors.

Imported by :mod:`semx.vlm` (which exports these names) and by :mod:`semx.vlm.cache`, so that
neither imports the other for them.
"""

from __future__ import annotations

import dataclasses
import os
import re
from typing import Any, Sequence

from semx.protocols import VlmResult

#: environment variables whose names contain one of these are treated as secrets
_SECRET_WORDS = ("KEY", "TOKEN", "SECRET", "PASSWORD")

#: a run of this many characters of a secret is scrubbed wherever it appears
SECRET_FRAGMENT = 8

#: what API keys look like, whoever's they are: masked (``sk-M****1e5b``), whole
#: (``sk-proj-...``), or as a bearer token
_KEY_SHAPES = (
    re.compile(r"[A-Za-z0-9_\-]{0,40}\*{3,}[A-Za-z0-9_\-]{2,}"),
    re.compile(r"\b(?:sk|rk|pk)-[A-Za-z0-9_\-]{8,}"),
    re.compile(r"(?i)\bbearer\s+[A-Za-z0-9._~+/\-]{8,}=*"),
)


def scrub_text(text: str, secrets: Sequence[str] = ()) -> str:
    """``text`` with each secret, any run of :data:`SECRET_FRAGMENT` of its characters, and
    anything shaped like an API key (see ``_KEY_SHAPES``) replaced by ``***``."""
    if not text:
        return text
    grams = {s[i:i + SECRET_FRAGMENT] for s in secrets if len(s) >= SECRET_FRAGMENT
             for i in range(len(s) - SECRET_FRAGMENT + 1)}
    if grams:
        hidden = bytearray(len(text))
        for j in range(len(text) - SECRET_FRAGMENT + 1):
            if text[j:j + SECRET_FRAGMENT] in grams:
                hidden[j:j + SECRET_FRAGMENT] = b"\x01" * SECRET_FRAGMENT
        if any(hidden):
            out, j = [], 0
            while j < len(text):
                if hidden[j]:
                    while j < len(text) and hidden[j]:
                        j += 1
                    out.append("***")
                else:
                    out.append(text[j])
                    j += 1
            text = "".join(out)
    for shape in _KEY_SHAPES:
        text = shape.sub("***", text)
    return text


def env_secrets(names: Sequence[str] = ()) -> list[str]:
    """Values of secret-looking environment variables (and of those in ``names``), 8+ characters."""
    return [value for name, value in os.environ.items()
            if len(value) >= SECRET_FRAGMENT and (name in names or any(w in name.upper() for w in _SECRET_WORDS))]


def scrub_secrets(text: str, names: Sequence[str] = ()) -> str:
    """``text`` with the values of secret-looking environment variables (and ``names``), their
    fragments and anything key-shaped as ``***`` (see :func:`scrub_text`)."""
    return scrub_text(text, env_secrets(names))


def scrub_result(result: VlmResult, names: Sequence[str] = ()) -> VlmResult:
    """``result`` with secrets scrubbed from its ``reason`` (a reply can echo a key)."""
    clean = scrub_secrets(result.reason, names)
    return result if clean == result.reason else dataclasses.replace(result, reason=clean)


def internal_failure(err: BaseException, key_env: Any = None) -> VlmResult:
    """``VlmResult(ok=False, error="internal")`` for an exception a VLM backend let out.

    ``reason`` keeps the exception type and a short message, with secrets scrubbed.
    """
    names = [key_env] if isinstance(key_env, str) else []
    return VlmResult(ok=False, error="internal", reason=scrub_secrets(f"{type(err).__name__}: {err}", names)[:300])
