"""A real Chat Completions server on 127.0.0.1 for the VLM backend tests.

Each request is answered by the next step of a script (the last step repeats; with ``cycle``
the script starts over instead). A step is a
dict: ``status`` (200), ``headers`` ({}), ``delay`` (seconds before replying), and either
``content`` (the assistant text), ``refusal``, ``json`` (a raw body) or ``body`` (raw bytes).
Every request is recorded (path, headers, parsed body) in ``requests``.
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


def chat_body(content=None, refusal=None, prompt_tokens=1000, completion_tokens=20, finish="stop"):
    return {
        "id": "chatcmpl-test",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": "gpt-4o",
        "choices": [{
            "index": 0,
            "message": {"role": "assistant", "content": content, "refusal": refusal},
            "finish_reason": finish,
        }],
        "usage": {"prompt_tokens": prompt_tokens, "completion_tokens": completion_tokens,
                  "total_tokens": prompt_tokens + completion_tokens},
    }


class ChatServer:
    def __init__(self, script=None, cycle=False):
        self.script = list(script or [{"content": '{"score": 0.5, "reason": "ok"}'}])
        self.cycle = cycle
        self.requests: list[dict] = []
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # keep test output clean
                pass

            def do_POST(self):
                length = int(self.headers.get("content-length", 0))
                raw = self.rfile.read(length)
                with server._lock:
                    index = len(server.requests)
                    server.requests.append({"path": self.path, "headers": {k.lower(): v for k, v in self.headers.items()},
                                            "body": json.loads(raw or b"{}")})
                    n = len(server.script)
                    step = server.script[index % n if server.cycle else min(index, n - 1)]
                if step.get("delay"):
                    time.sleep(step["delay"])
                status = step.get("status", 200)
                if "body" in step:
                    payload = step["body"]
                elif "json" in step:
                    payload = json.dumps(step["json"]).encode()
                else:
                    payload = json.dumps(chat_body(step.get("content"), step.get("refusal"),
                                                   step.get("prompt_tokens", 1000),
                                                   step.get("completion_tokens", 20))).encode()
                try:
                    self.send_response(status)
                    self.send_header("content-type", "application/json")
                    self.send_header("content-length", str(len(payload)))
                    for k, v in step.get("headers", {}).items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout tests)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    @property
    def count(self) -> int:
        return len(self.requests)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()
