"""Stream tokens: ``POST /v1/jobs/{id}/stream-token`` and ``/events?token=`` with keys on."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.api import stream_tokens
from service.api.stream_tokens import MAX_TTL_S, StreamTokenError, issue, verify
from tests.service.conftest import Live, cylinder, live_server, server_settings

PROBLEM = "application/problem+json"
ALICE = {"Authorization": "Bearer alice-key"}
BOB = {"Authorization": "Bearer bob-key"}
KEYS = frozenset({"alice-key", "bob-key"})
NOW = 1_800_000_000.0

# ---- the tokens themselves (pure functions, the clock passed in) -------------------------


def test_a_token_names_the_key_that_signed_it() -> None:
    minted = issue("bob-key", "job-1", now=NOW, ttl_s=60)
    assert minted.expires_at == NOW + 60
    assert verify(minted.token, "job-1", KEYS, now=NOW) == "bob-key"
    assert verify(minted.token, "job-1", KEYS, now=NOW + 59.9) == "bob-key"


def test_a_token_lives_at_most_five_minutes() -> None:
    assert MAX_TTL_S == 300
    assert issue("alice-key", "job-1", now=NOW, ttl_s=3600).expires_at == NOW + 300
    # Signed as if minted later (another replica's clock ahead, or a key holder forging a
    # long-lived token): refused, whatever the signature.
    ahead = issue("alice-key", "job-1", now=NOW + 60).token
    with pytest.raises(StreamTokenError, match="at most 300 s"):
        verify(ahead, "job-1", KEYS, now=NOW)


@pytest.mark.parametrize("late", [0.0, 0.5, 3600.0], ids=["at-expiry", "after", "hour-later"])
def test_an_expired_token_is_refused(late: float) -> None:
    minted = issue("alice-key", "job-1", now=NOW, ttl_s=10)
    with pytest.raises(StreamTokenError, match="expired"):
        verify(minted.token, "job-1", KEYS, now=minted.expires_at + late)


def test_a_token_for_another_job_or_from_an_unknown_key_is_refused() -> None:
    minted = issue("alice-key", "job-1", now=NOW)
    for job_id, keys in [("job-2", KEYS), ("job-1 ", KEYS), ("job-1", {"bob-key"})]:
        with pytest.raises(StreamTokenError, match="not valid for this job or key"):
            verify(minted.token, job_id, keys, now=NOW)
    with pytest.raises(StreamTokenError, match="not valid"):
        verify(issue("mallory-key", "job-1", now=NOW).token, "job-1", KEYS, now=NOW)


def tampered(token: str) -> Iterator[str]:
    """The token with each character replaced by another one of the same alphabet."""
    for index, char in enumerate(token):
        if char == ".":
            continue
        swap = ("1" if char != "1" else "2") if char.isdigit() else ("A" if char != "A" else "B")
        yield token[:index] + swap + token[index + 1 :]


def test_every_altered_character_is_refused() -> None:
    token = issue("alice-key", "job-1", now=NOW).token
    variants = list(tampered(token))
    assert len(variants) == len(token) - 1
    for variant in variants:
        with pytest.raises(StreamTokenError):
            verify(variant, "job-1", KEYS, now=NOW)


@pytest.mark.parametrize(
    "token",
    [
        "",
        "abc",
        "1800000300.",
        ".abc",
        "1800000300.short",
        "1800000300.a.b",
        "x" * 5000,
        "1800000300." + "é" * 43,
        "-1." + "A" * 43,
        "1800000300." + "A" * 43 + "=",
    ],
)
def test_malformed_tokens_are_refused(token: str) -> None:
    with pytest.raises(StreamTokenError):
        verify(token, "job-1", KEYS, now=NOW)


def test_the_signature_depends_on_key_job_and_expiry_only() -> None:
    one = issue("alice-key", "job-1", now=NOW).token
    assert issue("alice-key", "job-1", now=NOW).token == one  # deterministic
    assert (
        len(
            {
                one,
                issue("bob-key", "job-1", now=NOW).token,
                issue("alice-key", "job-2", now=NOW).token,
                issue("alice-key", "job-1", now=NOW + 1).token,
            }
        )
        == 4
    )
    assert "alice" not in one and stream_tokens._PURPOSE.decode() not in one


# ---- through the API, keys on ------------------------------------------------------------


def assert_unauthorized(response: httpx.Response, detail: str) -> None:
    assert response.status_code == 401, response.text
    assert response.headers["content-type"].startswith(PROBLEM)
    assert response.headers["www-authenticate"] == "Bearer"
    body = response.json()
    assert body["status"] == 401 and body["title"] == "Unauthorized"
    assert detail in body["detail"], body


def events(client: httpx.Client, url: str, **kwargs: Any) -> list[tuple[str | None, Any]]:
    """The (event, data) pairs of an SSE stream that ends when the job is finished."""
    found: list[tuple[str | None, Any]] = []
    with client.stream("GET", url, **kwargs) as stream:
        assert stream.status_code == 200, stream.read()
        assert stream.headers["content-type"].startswith("text/event-stream")
        event = None
        for line in stream.iter_lines():
            if line.startswith("event:"):
                event = line.removeprefix("event:").strip()
            elif line.startswith("data:"):
                found.append((event, json.loads(line.removeprefix("data:"))))
    return found


@pytest.fixture(scope="module")
def keyed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Live, str, str]]:
    """A server with keys on, and two finished jobs of alice's."""
    folder = tmp_path_factory.mktemp("tokens")
    cloud = cylinder(folder / "c.xyz", points=500)
    with live_server(server_settings(folder / "data", api_keys=KEYS)) as live:
        first = live.submit(cloud, '{"layers": 3}', headers=ALICE).json()["id"]
        second = live.submit(cloud, '{"layers": 3}', headers=ALICE).json()["id"]
        for job_id in (first, second):
            assert live.wait(job_id, headers=ALICE)["status"] == "succeeded"
        yield live, first, second


def token_for(live: Live, job_id: str, headers: dict[str, str] = ALICE) -> dict[str, Any]:
    response = live.client.post(f"/v1/jobs/{job_id}/stream-token", headers=headers)
    assert response.status_code == 200, response.text
    assert response.headers["cache-control"] == "no-store"
    body: dict[str, Any] = response.json()
    return body


def test_a_browser_follows_a_job_with_a_token_and_no_header(keyed: tuple[Live, str, str]) -> None:
    live, job_id, _ = keyed
    before = time.time()
    body = token_for(live, job_id)
    assert set(body) == {"token", "expires_at", "expires_in", "events_url"}
    assert 299 <= body["expires_in"] <= 300
    assert stream_tokens.verify(body["token"], job_id, KEYS, now=before) == "alice-key"
    assert body["events_url"] == f"/v1/jobs/{job_id}/events?token={body['token']}"
    found = events(live.client, body["events_url"])
    assert found[-1][0] == "status" and found[-1][1]["status"] == "succeeded"
    found = events(live.client, f"/v1/jobs/{job_id}/events", params={"token": body["token"]})
    assert found[-1][1]["id"] == job_id


def test_asking_for_a_token_needs_the_key_and_the_job(keyed: tuple[Live, str, str]) -> None:
    live, job_id, _ = keyed
    assert_unauthorized(live.client.post(f"/v1/jobs/{job_id}/stream-token"), "Bearer")
    wrong = {"Authorization": "Bearer wrong"}
    assert_unauthorized(live.client.post(f"/v1/jobs/{job_id}/stream-token", headers=wrong), "")
    response = live.client.post(f"/v1/jobs/{job_id}/stream-token", headers=BOB)
    assert response.status_code == 404 and response.headers["content-type"].startswith(PROBLEM)
    assert live.client.post("/v1/jobs/nope/stream-token", headers=ALICE).status_code == 404


def test_events_without_header_or_token_are_401(keyed: tuple[Live, str, str]) -> None:
    live, job_id, _ = keyed
    assert_unauthorized(live.client.get(f"/v1/jobs/{job_id}/events"), "Bearer")


def test_an_expired_token_is_401(keyed: tuple[Live, str, str]) -> None:
    live, job_id, _ = keyed
    old = stream_tokens.issue("alice-key", job_id, now=time.time() - 301).token
    response = live.client.get(f"/v1/jobs/{job_id}/events", params={"token": old})
    assert_unauthorized(response, "expired")


def test_a_token_for_another_job_is_401(keyed: tuple[Live, str, str]) -> None:
    live, first, second = keyed
    token = token_for(live, first)["token"]
    for other in (second, "no-such-job"):  # 401, not 404: a token says nothing of others
        response = live.client.get(f"/v1/jobs/{other}/events", params={"token": token})
        assert_unauthorized(response, "not valid for this job or key")


@pytest.mark.parametrize("how", ["signature", "expiry", "garbage", "unknown-key"])
def test_a_tampered_token_is_401(keyed: tuple[Live, str, str], how: str) -> None:
    live, job_id, _ = keyed
    token = token_for(live, job_id)["token"]
    expiry, signature = token.split(".")
    bad = {
        "signature": f"{expiry}.{signature[:-1]}{'A' if signature[-1] != 'A' else 'B'}",
        "expiry": f"{int(expiry) - 1}.{signature}",
        "garbage": "not-a-token",
        "unknown-key": stream_tokens.issue("mallory-key", job_id, now=time.time()).token,
    }[how]
    response = live.client.get(f"/v1/jobs/{job_id}/events", params={"token": bad})
    assert_unauthorized(response, "stream token")


def test_a_token_opens_the_events_only(keyed: tuple[Live, str, str]) -> None:
    live, job_id, _ = keyed
    token = token_for(live, job_id)["token"]
    for path in ("", "/result", "/result.svg", "/stream-token"):
        method = "POST" if path == "/stream-token" else "GET"
        response = live.client.request(method, f"/v1/jobs/{job_id}{path}", params={"token": token})
        assert_unauthorized(response, "Bearer")
    # A wrong header is not rescued by a good token; a good header needs no token.
    wrong = {"Authorization": "Bearer wrong"}
    url = f"/v1/jobs/{job_id}/events"
    assert_unauthorized(live.client.get(url, params={"token": token}, headers=wrong), "Bearer")
    assert events(live.client, url, headers=ALICE)[-1][1]["status"] == "succeeded"
    # Bob's token for his key cannot be made for alice's job, and a key's own token for
    # alice's job id (forged by bob) finds no job of bob's.
    forged = stream_tokens.issue("bob-key", job_id, now=time.time()).token
    assert live.client.get(url, params={"token": forged}).status_code == 404


def test_the_token_lifetime_comes_from_the_settings(tmp_path: Path) -> None:
    cloud = cylinder(tmp_path / "c.xyz", points=300)
    settings = server_settings(tmp_path / "data", api_keys=KEYS, stream_token_ttl_s=1.0)
    with live_server(settings, run_workers=False) as live:
        job_id = live.submit(cloud, headers=ALICE).json()["id"]
        body = token_for(live, job_id)
        assert body["expires_in"] <= 1
        expires_at = int(body["token"].split(".")[0])
        assert expires_at - time.time() <= 1
        time.sleep(max(0.0, expires_at - time.time()) + 0.05)
        response = live.client.get(f"/v1/jobs/{job_id}/events", params={"token": body["token"]})
        assert_unauthorized(response, "expired")


def test_with_keys_off_a_token_is_issued_and_not_needed(live: Live, cloud: Path) -> None:
    job_id = live.submit(cloud, '{"layers": 3}').json()["id"]
    body = token_for(live, job_id, headers={})
    assert body["events_url"].startswith(f"/v1/jobs/{job_id}/events?token=")
    for token in (body["token"], "anything"):
        found = events(live.client, f"/v1/jobs/{job_id}/events", params={"token": token})
        assert found[-1][0] == "status"


def first_event(client: httpx.Client, url: str) -> tuple[str | None, Any]:
    """Open the SSE stream, read its first event, then hang up (as a dropped connection)."""
    event = None
    with client.stream("GET", url) as stream:
        assert stream.status_code == 200, stream.read()
        for line in stream.iter_lines():
            if line.startswith("event:"):
                event = line.removeprefix("event:").strip()
            elif line.startswith("data:"):
                return event, json.loads(line.removeprefix("data:"))
    raise AssertionError("the stream ended without an event")


def test_a_stream_reopened_after_its_token_expired_is_401_and_a_fresh_token_opens_it(
    tmp_path: Path,
) -> None:
    """An ``EventSource`` reconnects with the URL it was given: once that token has
    expired the reconnect gets 401, and the page must ask for a fresh token, which works.

    No workers: the job stays queued, so the stream stays open until the client hangs up.
    The lifetime (5 s, so at least 4 s after rounding) comes from the settings.
    """
    cloud = cylinder(tmp_path / "c.xyz", points=300)
    settings = server_settings(tmp_path / "data", api_keys=KEYS, stream_token_ttl_s=5.0)
    with live_server(settings, run_workers=False) as live:
        job_id = live.submit(cloud, headers=ALICE).json()["id"]
        body = token_for(live, job_id)
        assert first_event(live.client, body["events_url"]) == (
            "progress",
            {"status": "queued", "layers_done": 0, "layers_total": 8},
        )
        expires_at = int(body["token"].split(".")[0])
        time.sleep(max(0.0, expires_at - time.time()) + 0.05)
        assert_unauthorized(live.client.get(body["events_url"]), "expired")
        fresh = token_for(live, job_id)
        assert fresh["token"] != body["token"]
        assert first_event(live.client, fresh["events_url"])[1]["status"] == "queued"
        # ... and the expired one stays refused beside it.
        assert_unauthorized(live.client.get(body["events_url"]), "expired")
