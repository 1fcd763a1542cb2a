"""uvicorn's HTTP/1.1 protocol (h11) with one change: a request it cannot parse — a bad Content-Length, a broken
request line, headers too large — gets the API's JSON error body instead of uvicorn's plain-text one, so every
error a client can meet is ``{"detail": ...}`` (#19)."""

from __future__ import annotations

import json

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from egosim.api.headers import SECURITY_HEADERS


class JsonErrorH11Protocol(H11Protocol):
    def send_400_response(self, msg: str) -> None:
        detail = f"malformed HTTP request ({msg.rstrip('.')}): check the request line, the headers and Content-Length"
        body = json.dumps({"detail": detail}).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                   (b"connection", b"close"), *SECURITY_HEADERS]  # fmt: skip
        for event in (h11.Response(status_code=400, headers=headers, reason=b"Bad Request"), h11.Data(data=body),
                      h11.EndOfMessage()):  # fmt: skip
            self.transport.write(self.conn.send(event))
        self.transport.close()
