"""Stream tokens: short-lived signed tokens that let a browser follow one job's events.

A browser's ``EventSource`` cannot send ``Authorization``; with API keys on, a page asks
``POST /v1/jobs/{id}/stream-token`` (with its key) for a token and opens
``/v1/jobs/{id}/events?token=...``. A token is ``EXPIRES.SIGNATURE``: ``EXPIRES`` the Unix
second it stops being valid, ``SIGNATURE`` the unpadded base64url HMAC-SHA256 of the job id
and ``EXPIRES`` under a key derived from the caller's API key. So a token

- works for that job only (the job id is signed, not carried),
- works for that key only, and stops working when the key is removed from
  ``SLICER_API_KEYS`` (every replica that knows the keys can check it: no shared state),
- lives at most ``MAX_TTL_S`` (5 minutes), even if signed with a longer lifetime.

Pure functions of their arguments (the clock is passed in), so every case is testable.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import re
from collections.abc import Iterable
from dataclasses import dataclass

MAX_TTL_S = 300
_PURPOSE = b"slicer stream token v1"  # the API key signs only through this derived key
_SHAPE = re.compile(r"^(\d{1,12})\.([A-Za-z0-9_-]{43})$")  # 43 = len(b64(sha256)) unpadded


class StreamTokenError(ValueError):
    """A token that does not let its bearer follow the job (the message says why)."""


@dataclass(frozen=True)
class StreamToken:
    """A token and the Unix time at which it expires."""

    token: str
    expires_at: int


def issue(key: str, job_id: str, *, now: float, ttl_s: float = MAX_TTL_S) -> StreamToken:
    """A token for ``job_id`` signed with API key ``key``, valid for ``ttl_s`` seconds
    from ``now`` (at most `MAX_TTL_S`, rounded down to a whole second)."""
    expires_at = int(now + min(ttl_s, MAX_TTL_S))
    return StreamToken(f"{expires_at}.{_signature(key, job_id, expires_at)}", expires_at)


def verify(token: str, job_id: str, keys: Iterable[str], *, now: float) -> str:
    """The API key that signed ``token`` for ``job_id``; the token must not be expired.

    Raises
    ------
    StreamTokenError
        Malformed; signed for another job or with a key not in ``keys`` (or altered);
        expired; or expiring further ahead than `MAX_TTL_S`.
    """
    match = _SHAPE.match(token)
    if match is None:
        raise StreamTokenError("malformed stream token")
    expires_at = int(match.group(1))
    signature = match.group(2).encode()
    signer = None
    for key in keys:  # every key is tried: no early exit that would time the match
        if hmac.compare_digest(_signature(key, job_id, expires_at).encode(), signature):
            signer = key
    if signer is None:
        raise StreamTokenError("the stream token is not valid for this job or key")
    if now >= expires_at:
        raise StreamTokenError("the stream token has expired: ask for a new one")
    if expires_at > now + MAX_TTL_S + 1:
        raise StreamTokenError(f"a stream token lives at most {MAX_TTL_S} s")
    return signer


def _signature(key: str, job_id: str, expires_at: int) -> str:
    derived = hmac.new(key.encode(), _PURPOSE, hashlib.sha256).digest()
    message = f"{job_id}\n{expires_at}".encode()
    mac = hmac.new(derived, message, hashlib.sha256).digest()
    return base64.urlsafe_b64encode(mac).rstrip(b"=").decode()
