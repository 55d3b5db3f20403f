"""Tracking states carry a signed issue time; old ones are refused (issue 17)."""

from __future__ import annotations

import base64
import hmac
import json

import pytest

from proute.errors import InvalidState
from service.state import CLOCK_SKEW_S, StateSigner

KEY = b"k" * 32


class Clock:
    """A settable clock (seconds since the epoch)."""

    def __init__(self, now: float) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def test_fresh_state_verifies_until_max_age() -> None:
    clock = Clock(1_000_000.0)
    signer = StateSigner(KEY, max_age_s=60, clock=clock)
    envelope = signer.sign("p_1", {"edge": 0})
    clock.now += 60
    assert signer.verify("p_1", envelope) == {"edge": 0}
    clock.now += 1
    with pytest.raises(InvalidState) as caught:
        signer.verify("p_1", envelope)
    assert caught.value.code == "state_expired"
    assert caught.value.details["max_age_s"] == 60
    assert "start again with state: null" in caught.value.message


def test_issue_time_is_signed() -> None:
    clock = Clock(1_000_000.0)
    signer = StateSigner(KEY, max_age_s=60, clock=clock)
    payload, _ = signer.sign("p_1", {"edge": 0})["token"].split(".")
    decoded = json.loads(base64.urlsafe_b64decode(payload + "=" * (-len(payload) % 4)))
    assert decoded["iat"] == 1_000_000
    # a client that rewrites iat to look fresh breaks the signature
    decoded["iat"] = 2_000_000
    forged = base64.urlsafe_b64encode(json.dumps(decoded).encode()).rstrip(b"=").decode()
    clock.now = 2_000_000.0
    with pytest.raises(InvalidState) as caught:
        signer.verify("p_1", {"v": 1, "token": forged + ".AAAA"})
    assert caught.value.code == "invalid_state"


def test_future_issue_time_within_clock_skew_only() -> None:
    clock = Clock(1_000_000.0)
    signer = StateSigner(KEY, max_age_s=60, clock=clock)
    envelope = signer.sign("p_1", {})
    clock.now -= CLOCK_SKEW_S  # this replica's clock is behind the issuer's
    assert signer.verify("p_1", envelope) == {}
    clock.now -= 1
    with pytest.raises(InvalidState, match="issued -61 s ago"):
        signer.verify("p_1", envelope)


def test_state_without_issue_time_is_refused() -> None:
    # a correctly signed state of the previous format (no iat)
    canonical = json.dumps({"plan_id": "p_1", "state": {}}, sort_keys=True, separators=(",", ":"))
    payload = base64.urlsafe_b64encode(canonical.encode()).rstrip(b"=")
    mac = base64.urlsafe_b64encode(hmac.digest(KEY, payload, "sha256")).rstrip(b"=")
    envelope = {"v": 1, "token": (payload + b"." + mac).decode()}
    with pytest.raises(InvalidState) as caught:
        StateSigner(KEY).verify("p_1", envelope)
    assert caught.value.code == "state_expired"


def test_max_age_must_be_positive() -> None:
    with pytest.raises(ValueError, match="max_age_s"):
        StateSigner(KEY, max_age_s=0)
