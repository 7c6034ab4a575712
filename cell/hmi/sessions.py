"""Login sessions: a random token in an HttpOnly, SameSite=Strict cookie, a CSRF token per
session that every state-changing request must echo in ``X-CSRF-Token``, an idle and an absolute
expiry. Sessions live in the server's memory: a restarted HMI asks everyone to log in again."""

from __future__ import annotations

import hmac
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass

from cell.hmi.users import Role

COOKIE = "cell_hmi_session"
CSRF_HEADER = "X-CSRF-Token"


@dataclass
class Session:
    token: str
    user: str
    role: Role
    csrf: str
    created_at: float
    seen_at: float

    def csrf_ok(self, given: str | None) -> bool:
        return given is not None and hmac.compare_digest(given, self.csrf)


class Sessions:
    def __init__(
        self,
        idle_s: float = 30 * 60,
        max_s: float = 12 * 3600,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.idle_s = idle_s
        self.max_s = max_s
        self._clock = clock
        self._by_token: dict[str, Session] = {}

    def create(self, user: str, role: Role) -> Session:
        now = self._clock()
        s = Session(secrets.token_urlsafe(32), user, role, secrets.token_urlsafe(32), now, now)
        self._by_token[s.token] = s
        self._expire(now)
        return s

    def get(self, token: str | None, touch: bool = True) -> Session | None:
        """The live session of a token, or None; ``touch``: the request counts as activity (an
        open event stream does not, so an idle panel still logs out)."""
        if not token:
            return None
        s = self._by_token.get(token)
        now = self._clock()
        if s is None:
            return None
        if now - s.seen_at > self.idle_s or now - s.created_at > self.max_s:
            del self._by_token[token]
            return None
        if touch:
            s.seen_at = now
        return s

    def end(self, token: str | None) -> None:
        if token:
            self._by_token.pop(token, None)

    def end_user(self, user: str) -> int:
        """End every session of a user (disabled, or a new password); returns how many."""
        ended = [t for t, s in self._by_token.items() if s.user == user]
        for t in ended:
            del self._by_token[t]
        return len(ended)

    def _expire(self, now: float) -> None:
        for t, s in list(self._by_token.items()):
            if now - s.seen_at > self.idle_s or now - s.created_at > self.max_s:
                del self._by_token[t]
