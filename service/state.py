"""Signed tracking states: the server keeps no session, the client carries the state.

The library's tracking state is a plain JSON dict. The service hands the client an
envelope ``{"v": 1, "token": "<payload>.<signature>"}`` where ``payload`` is the
base64url of the canonical JSON ``{"iat": ..., "plan_id": ..., "state": ...}`` (sorted
keys, compact separators) and ``signature`` the base64url HMAC-SHA256 of ``payload``
under the service key. Signing the exact bytes (not a re-serialisation of what the client
sends back) makes verification independent of how the client's JSON library prints numbers.

``iat`` is the issue time (Unix seconds, signed with the rest): a state older than
``max_age_s`` (``PROUTE_STATE_MAX_AGE_S``) is refused with 422 ``state_expired``, so a
captured state cannot be replayed forever (issue 17). Each /track answer carries a fresh
state, so a client that keeps tracking never meets the limit; one that pauses longer
starts again with ``state: null``. Up to :data:`CLOCK_SKEW_S` in the future is accepted
(replicas' clocks differ a little). A state without ``iat`` (issued before this change)
is refused as expired.

Key: ``PROUTE_STATE_SECRET`` when set (every replica must share it); otherwise a random
key created on first use and kept in the plan store, so restarts and replicas sharing
the store accept each other's states.
"""

from __future__ import annotations

import base64
import binascii
import hmac
import json
import time
from collections.abc import Callable
from typing import Any

from proute.errors import InvalidState

__all__ = ["CLOCK_SKEW_S", "DEFAULT_MAX_AGE_S", "STATE_VERSION", "StateSigner"]

STATE_VERSION = 1
#: The canonical JSON of a signed payload (one encoder, not one per ``json.dumps`` call).
_CANONICAL = json.JSONEncoder(sort_keys=True, separators=(",", ":"))
#: Largest token accepted (the body limit bounds it too; this keeps decoding cheap).
MAX_TOKEN_CHARS = 4 * 1024 * 1024
#: Default largest age of a state (seconds): an hour without a /track step.
DEFAULT_MAX_AGE_S = 3600.0
#: Seconds an issue time may lie in the future (clock differences between replicas).
CLOCK_SKEW_S = 60.0


def _b64(data: bytes) -> bytes:
    return base64.urlsafe_b64encode(data).rstrip(b"=")


def _unb64(data: bytes) -> bytes:
    return base64.urlsafe_b64decode(data + b"=" * (-len(data) % 4))


def _now() -> float:
    """The issue clock (a module function, so that a test can freeze it)."""
    return time.time()


class StateSigner:
    """Sign and verify tracking states for one key.

    Parameters
    ----------
    key
        HMAC-SHA256 key (at least 16 bytes).
    max_age_s
        States issued longer ago than this are refused (``state_expired``).
    clock
        Seconds since the epoch (default: :func:`_now`, ``time.time``).
    """

    def __init__(
        self,
        key: bytes,
        *,
        max_age_s: float = DEFAULT_MAX_AGE_S,
        clock: Callable[[], float] | None = None,
    ) -> None:
        if len(key) < 16:
            raise ValueError("the state-signing key must have at least 16 bytes")
        if not max_age_s > 0:
            raise ValueError(f"max_age_s must be positive, got {max_age_s}")
        self._key = key
        self.max_age_s = float(max_age_s)
        self._clock = clock if clock is not None else lambda: _now()

    def _mac(self, payload: bytes) -> bytes:
        """The base64url (unpadded) HMAC-SHA256 of ``payload`` (one-shot ``hmac.digest``)."""
        return _b64(hmac.digest(self._key, payload, "sha256"))

    def sign(self, plan_id: str, state: dict[str, Any]) -> dict[str, Any]:
        """The envelope the client receives as ``state``."""
        issued = int(self._clock())
        canonical = _CANONICAL.encode({"iat": issued, "plan_id": plan_id, "state": state})
        payload = _b64(canonical.encode())
        return {"v": STATE_VERSION, "token": (payload + b"." + self._mac(payload)).decode("ascii")}

    def verify(self, plan_id: str, envelope: dict[str, Any]) -> dict[str, Any]:
        """The library state inside a client's envelope.

        Raises
        ------
        InvalidState
            Code ``invalid_state`` for a malformed, tampered or foreign envelope (signed
            for another plan or by another key); ``state_expired`` for one issued more
            than ``max_age_s`` ago.
        """
        token = envelope.get("token")
        if envelope.get("v") != STATE_VERSION or not isinstance(token, str):
            raise InvalidState(
                'state must be the "state" object of a previous /track response, unchanged',
                field="state",
            )
        if len(token) > MAX_TOKEN_CHARS or token.count(".") != 1 or not token.isascii():
            # (a non-ASCII token cannot be ours, and would not encode to ASCII below)
            raise InvalidState("state token is malformed", field="state")
        payload, signature = token.encode("ascii").split(b".")
        if not hmac.compare_digest(signature, self._mac(payload)):
            raise InvalidState(
                "state signature does not match: the state was altered or issued by "
                "another deployment",
                field="state",
            )
        try:
            decoded = json.loads(_unb64(payload))
        except (ValueError, binascii.Error):
            raise InvalidState("state token is malformed", field="state") from None
        if not isinstance(decoded, dict) or decoded.get("plan_id") != plan_id:
            raise InvalidState(
                f"state belongs to plan {decoded.get('plan_id')!r}, not {plan_id!r}"
                if isinstance(decoded, dict)
                else "state token is malformed",
                field="state",
            )
        state = decoded.get("state")
        if not isinstance(state, dict):
            raise InvalidState("state token is malformed", field="state")
        issued = decoded.get("iat")
        now = self._clock()
        if not isinstance(issued, int) or isinstance(issued, bool):
            raise InvalidState(
                "state has no issue time (issued by an older version); start again with "
                "state: null",
                code="state_expired",
                field="state",
            )
        age = now - issued
        if age > self.max_age_s or age < -CLOCK_SKEW_S:
            raise InvalidState(
                f"state was issued {age:.0f} s ago; states older than {self.max_age_s:g} s "
                "are refused: start again with state: null",
                code="state_expired",
                field="state",
                age_s=round(age, 3),
                max_age_s=self.max_age_s,
            )
        return state
