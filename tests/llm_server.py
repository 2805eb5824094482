"""A fake OpenAI-compatible LLM server on loopback, for fault tests.

`FakeLLMServer` serves ``POST /v1/chat/completions`` on 127.0.0.1 (a free port) from a
thread. What each request gets is decided by ``script(n, messages)``, n counting the
requests from 0, which returns a `Reply`: a normal completion holding some text, an
HTTP error status with headers, a raw body, a hang (the client times out), a connection
dropped in the middle of the answer, or a hold (the request waits until `release`, for
killing a client mid-call). Requests are recorded in `requests`.

Reached from the teacher as ``--model openai/fake --api-base <server.url>``.
"""

from __future__ import annotations

import json
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from acl_llm.teachers.llm.mock import mock_answer

Messages = list[dict[str, Any]]


@dataclass(frozen=True)
class Reply:
    """What the server does with one request (see the constructors below)."""

    kind: str  # "content", "status", "raw", "hang", "drop", "hold"
    status: int = 200
    body: bytes = b""
    headers: dict[str, str] = field(default_factory=dict)
    content: Any = None


def rules_text(messages: Messages) -> str:
    """The answer of the offline mock's rules to the conversation (parameters, or a move
    when the request asks for one), as bare JSON."""
    return json.dumps(mock_answer(messages)[0])


def answer(messages: Messages) -> Reply:
    """A sensible answer: the rules' choice."""
    return Reply("content", content=rules_text(messages))


def content(text: Any) -> Reply:
    """A well-formed completion whose message content is ``text`` (any JSON value)."""
    return Reply("content", content=text)


def status(code: int, headers: dict[str, str] | None = None, message: str = "fault") -> Reply:
    body = json.dumps({"error": {"message": message, "type": "server_error", "code": code}})
    return Reply("status", status=code, body=body.encode(), headers=headers or {})


def raw(body: bytes, code: int = 200) -> Reply:
    """``body`` as is, with a JSON content type."""
    return Reply("raw", status=code, body=body)


HANG, DROP, HOLD = Reply("hang"), Reply("drop"), Reply("hold")


def first_attempts(broken: Reply) -> Callable[[int, Messages], Reply]:
    """A script: the first request of every decision gets ``broken``, repairs and
    retries an answer. A decision's first request holds no assistant message."""
    attempts: dict[str, int] = {}

    def script(n: int, messages: Messages) -> Reply:
        if any(m["role"] == "assistant" for m in messages):
            return answer(messages)
        key = json.dumps(messages, sort_keys=True)
        attempts[key] = attempts.get(key, 0) + 1
        return broken if attempts[key] == 1 else answer(messages)

    return script


def llama_cpp(requests: list[dict[str, Any]]) -> Callable[[int, Messages], Reply]:
    """A script answering as llama.cpp's server does for a small model: under a bare
    ``{"type": "json_object"}`` its grammar admits any JSON object and the model writes
    ``{}``; given the answer's schema (``json_object`` with ``schema``, llama.cpp's own
    form, or ``json_schema``) the answer follows it (the rules' choice here).

    Args:
        requests: the server's `FakeLLMServer.requests`, read for each request's body.

    Returns:
        The script, for `FakeLLMServer.script`.
    """

    def script(n: int, messages: Messages) -> Reply:
        fmt = requests[n]["body"].get("response_format") or {}
        if "schema" in fmt or fmt.get("type") == "json_schema":
            return answer(messages)
        return content("{}")

    return script


class FakeLLMServer:
    """See the module docstring; use as a context manager."""

    @classmethod
    def llama_cpp(cls) -> FakeLLMServer:
        """A server that answers as llama.cpp's does (`llama_cpp`)."""
        server = cls()
        server.script = llama_cpp(server.requests)
        return server

    def __init__(self, script: Callable[[int, Messages], Reply] | None = None) -> None:
        self.script = script or (lambda n, messages: answer(messages))
        self.requests: list[dict[str, Any]] = []
        self.holding = threading.Event()  # set when a request is held
        self._release = threading.Event()
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args: Any) -> None:  # quiet
                pass

            def do_POST(self) -> None:
                length = int(self.headers.get("content-length") or 0)
                body = json.loads(self.rfile.read(length) or b"{}")
                with server._lock:
                    n = len(server.requests)
                    server.requests.append(
                        {"path": self.path, "body": body, "auth": self.headers.get("authorization")}
                    )
                reply = server.script(n, body.get("messages", []))
                server._send(self, reply, body)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/v1"
        self._thread = threading.Thread(target=self.httpd.serve_forever, args=(0.02,), daemon=True)

    def __enter__(self) -> FakeLLMServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
        self.httpd.shutdown()
        self.httpd.server_close()

    def release(self) -> None:
        """Let held and hanging requests go (they then close without an answer)."""
        self._release.set()

    def _send(self, h: BaseHTTPRequestHandler, reply: Reply, request: dict[str, Any]) -> None:
        try:
            if reply.kind in ("hang", "hold"):
                if reply.kind == "hold":
                    self.holding.set()
                self._release.wait(60)
                h.close_connection = True
                return
            if reply.kind == "content":
                body = json.dumps(completion(reply.content, request)).encode()
                code, headers = 200, {}
            else:
                body, code, headers = reply.body, reply.status, reply.headers
            h.send_response(code)
            h.send_header("content-type", "application/json")
            for key, value in headers.items():
                h.send_header(key, value)
            if reply.kind == "drop":
                body = json.dumps(completion("x" * 200, request)).encode()
                h.send_header("content-length", str(len(body)))
                h.end_headers()
                h.wfile.write(body[: len(body) // 3])
                h.wfile.flush()
                h.connection.shutdown(socket.SHUT_RDWR)
                h.close_connection = True
                return
            h.send_header("content-length", str(len(body)))
            h.end_headers()
            h.wfile.write(body)
        except OSError:  # the client went away (killed, timed out): nothing to answer
            h.close_connection = True


def completion(text: Any, request: dict[str, Any]) -> dict[str, Any]:
    """An OpenAI chat completion holding ``text``."""
    return {
        "id": "chatcmpl-fake",
        "object": "chat.completion",
        "created": 0,
        "model": request.get("model", "fake"),
        "choices": [
            {"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": text}}
        ],
        "usage": {"prompt_tokens": 100, "completion_tokens": 10, "total_tokens": 110},
    }


def closed_port() -> int:
    """A loopback port nothing listens on (connections are refused)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
