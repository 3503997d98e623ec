"""HMI settings: a frozen dataclass built by :func:`~gridresponder.hmi.app.create_app`.

Nothing is read at import time; every value has a default except the database path.
"""

from __future__ import annotations

import ipaddress
import os
import socket
from dataclasses import dataclass, field, fields
from pathlib import Path

from gridresponder.errors import InputError
from gridresponder.respond.store_auth import LoginPolicy

SESSION_COOKIE = "gr_session"
CSRF_HEADER = "x-csrf-token"
CSRF_FIELD = "csrf_token"
#: Host names every HMI accepts (besides its bind address and ``allowed_hosts``).
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "[::1]")
#: Largest id or cursor an integer path or query value may have (SQLite's INTEGER).
MAX_ID = 2**63 - 1


def is_loopback(host: str) -> bool:
    """Whether a bind address or host name is the local machine only."""
    name = host.strip("[]").lower()
    if name in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def is_wildcard(host: str) -> bool:
    """Whether a bind address means every interface (``0.0.0.0``, ``::`` or empty)."""
    name = host.strip("[]")
    if not name:
        return True
    try:
        return ipaddress.ip_address(name).is_unspecified
    except ValueError:
        return False


def host_key(host: str) -> str:
    """A host name as the Host header carries it, for comparing: lower case, IPv6 in brackets.

    Raises:
        InputError: not a plausible host name or address.
    """
    name = host.strip().lower().rstrip(".")
    if name == "*":
        return name
    bare = name[1:-1] if name.startswith("[") and name.endswith("]") else name
    if ":" in bare:
        try:
            return f"[{ipaddress.IPv6Address(bare)}]"
        except ValueError:
            raise InputError(f"allowed host {host!r} is not a host name or address") from None
    if not bare or len(bare) > 253 or not all(c.isalnum() or c in "-._" for c in bare):
        raise InputError(f"allowed host {host!r} is not a host name or address")
    return bare


@dataclass(frozen=True, slots=True)
class HmiSettings:
    """How the HMI behaves.

    Attributes:
        db_path: the event store (SQLite file).
        bind_host: the address the server listens on: allowed as a Host name (the
            machine's name when it is a wildcard such as ``0.0.0.0``); off loopback, plain
            HTTP is logged as a warning.
        allowed_hosts: Host header names accepted besides the bind address and
            :data:`LOOPBACK_HOSTS` (``"*"``: any; the check stops DNS rebinding).
        session_ttl_s: lifetime of an operator session.
        cookie_secure: mark the session cookie ``Secure`` (serve over HTTPS).
        max_body_bytes: largest request body of any content type; more gets 413.
        sse_max_s: longest a server-sent event stream stays open (the browser reconnects).
        sse_heartbeat_s: seconds between heartbeat comments on an idle stream.
        sse_poll_s: how often a stream polls the store for new events.
        sse_max_streams: concurrent streams of this worker; more get 503.
        sse_max_streams_per_user: concurrent streams of one operator; more get 429.
        login_max_user_failures: failed logins of one user name within
            ``login_window_s`` that lock it for ``login_lockout_s``.
        login_max_client_failures: the same, for one client address.
        login_window_s: how far back failed logins count, seconds.
        login_lockout_s: how long a lockout lasts, seconds.
        login_concurrency: password checks (scrypt, ~50 ms of CPU each) run at once
            (default: half the CPU cores, at least 1, so pages keep a core).
        login_queue: logins that may wait for a check; more get 503 at once.
        vm_min_pu: low end of the normal voltage band.
        vm_max_pu: high end of the normal voltage band.
        vm_tol_pu: band tolerance (a PV bus held exactly at the edge is in band), as
            everywhere else in GridResponder.
        rtt_slow_ms: an outstation RTT at or above this is shown as slow.
    """

    db_path: Path
    bind_host: str = "127.0.0.1"
    allowed_hosts: tuple[str, ...] = ()
    session_ttl_s: float = 8 * 3600.0
    cookie_secure: bool = False
    max_body_bytes: int = 64 * 1024
    sse_max_s: float = 300.0
    sse_heartbeat_s: float = 15.0
    sse_poll_s: float = 0.25
    sse_max_streams: int = 64
    sse_max_streams_per_user: int = 4
    login_max_user_failures: int = 5
    login_max_client_failures: int = 20
    login_window_s: float = 900.0
    login_lockout_s: float = 900.0
    login_concurrency: int = field(default_factory=lambda: max(1, (os.cpu_count() or 2) // 2))
    login_queue: int = 32
    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    vm_tol_pu: float = 1e-6
    rtt_slow_ms: float = 100.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "allowed_hosts", tuple(host_key(h) for h in self.allowed_hosts))
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, int | float) and not isinstance(value, bool) and value <= 0:
                raise InputError(f"HMI setting {f.name} must be above 0, got {value}")

    def login_policy(self) -> LoginPolicy:
        """The store's lockout policy from these settings."""
        return LoginPolicy(
            max_user_failures=self.login_max_user_failures,
            max_client_failures=self.login_max_client_failures,
            window_s=self.login_window_s,
            lockout_s=self.login_lockout_s,
        )

    def host_names(self) -> frozenset[str]:
        """Every Host name accepted (``"*"`` in it: any)."""
        names = {*LOOPBACK_HOSTS, *self.allowed_hosts}
        local = socket.gethostname() if is_wildcard(self.bind_host) else self.bind_host
        try:
            names.add(host_key(local))
        except InputError:  # an odd machine name: only the explicit names then
            pass
        return frozenset(names)
