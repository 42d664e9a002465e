"""uvicorn's h11 protocol with read timeouts: a stalled client cannot hold a connection.

uvicorn closes idle keep-alive connections, but waits for ever on a client that sends
half of its headers, or stops sending an upload's body (each such upload holds a
descriptor and a temp file). This protocol closes the connection when

- the request line and headers are not complete ``header_timeout_s`` after the
  connection opened (or after the previous response), or
- no byte of a request body arrives for ``body_timeout_s`` while the body is incomplete
  (not counted while uvicorn itself has paused reading because the app is behind).

A closed upload ends as a client disconnect: the partial temp file is removed.
"""

from __future__ import annotations

import asyncio
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol


class TimedH11Protocol(H11Protocol):
    """``H11Protocol`` plus the header and body read timeouts (class attributes)."""

    header_timeout_s = 20.0
    body_timeout_s = 30.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._read_timer: asyncio.TimerHandle | None = None
        self._reading_body = False

    @classmethod
    def with_timeouts(cls, header_timeout_s: float, body_timeout_s: float) -> type[H11Protocol]:
        """A subclass with these timeouts (uvicorn takes a protocol class)."""
        attributes = {"header_timeout_s": header_timeout_s, "body_timeout_s": body_timeout_s}
        return type("TimedH11Protocol", (cls,), attributes)

    def _arm(self, delay: float) -> None:
        self._disarm()
        self._read_timer = self.loop.call_later(delay, self._read_timed_out)

    def _disarm(self) -> None:
        if self._read_timer is not None:
            self._read_timer.cancel()
            self._read_timer = None

    def _read_timed_out(self) -> None:
        self._read_timer = None
        if self.transport.is_closing():
            return
        if self._reading_body and self.flow.read_paused:
            self._arm(self.body_timeout_s)  # the app is behind, not the client
            return
        stage = "body" if self._reading_body else "headers"
        self.logger.info("closing a stalled connection (no complete %s in time)", stage)
        self.transport.close()

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm(self.header_timeout_s)

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self.transport.is_closing():
            self._disarm()
            return
        in_request = self.cycle is not None and not self.cycle.response_complete
        if not in_request:
            return  # still waiting for complete headers: the header timer runs on
        body_done = self.conn.their_state in (h11.DONE, h11.MUST_CLOSE, h11.CLOSED, h11.ERROR)
        if body_done:
            self._reading_body = False
            self._disarm()
        else:
            self._reading_body = True
            self._arm(self.body_timeout_s)

    def on_response_complete(self) -> None:
        self._reading_body = False
        super().on_response_complete()  # may already start a pipelined request
        in_request = self.cycle is not None and not self.cycle.response_complete
        if not self.transport.is_closing() and not in_request:
            self._arm(self.header_timeout_s)  # the next request's headers
