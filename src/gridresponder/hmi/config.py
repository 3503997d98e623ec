"""HMI settings: a frozen dataclass built by :func:`~gridresponder.hmi.app.create_app`.

Nothing is read at import time; every value has a default except the database path.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SESSION_COOKIE = "gr_session"
CSRF_HEADER = "x-csrf-token"
CSRF_FIELD = "csrf_token"


@dataclass(frozen=True, slots=True)
class HmiSettings:
    """How the HMI behaves.

    Attributes:
        db_path: the event store (SQLite file).
        session_ttl_s: lifetime of an operator session.
        cookie_secure: mark the session cookie ``Secure`` (serve over HTTPS).
        sse_max_s: longest a server-sent event stream stays open (the browser reconnects).
        sse_heartbeat_s: seconds between heartbeat comments on an idle stream.
        sse_poll_s: how often a stream polls the store for new events.
        sse_max_streams: concurrent streams; more get 503.
        max_form_bytes: largest accepted form body.
        vm_min_pu: low end of the normal voltage band.
        vm_max_pu: high end of the normal voltage band.
        vm_tol_pu: band tolerance (a PV bus held exactly at the edge is in band), as
            everywhere else in GridResponder.
        rtt_slow_ms: an outstation RTT at or above this is shown as slow.
    """

    db_path: Path
    session_ttl_s: float = 8 * 3600.0
    cookie_secure: bool = False
    sse_max_s: float = 300.0
    sse_heartbeat_s: float = 15.0
    sse_poll_s: float = 0.25
    sse_max_streams: int = 64
    max_form_bytes: int = 64 * 1024
    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    vm_tol_pu: float = 1e-6
    rtt_slow_ms: float = 100.0
