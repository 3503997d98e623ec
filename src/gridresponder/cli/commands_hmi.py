"""``gridresponder users ...`` and ``gridresponder hmi``: operator accounts and the web HMI.

Every input is checked before anything is printed or served: a bad value is one line on
stderr and exit code 2 (raised as :class:`~gridresponder.errors.InputError`).
"""

from __future__ import annotations

import socket
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from gridresponder.cli import checks
from gridresponder.cli._common import console, print_json
from gridresponder.errors import InputError
from gridresponder.respond.passwords import check_password

if TYPE_CHECKING:
    from gridresponder.respond.store import EventStore

users_app = typer.Typer(help="Operator accounts of the HMI.", no_args_is_help=True)

DbOption = Annotated[Path, typer.Option("--db", help="event store (SQLite file)")]
NameArg = Annotated[str, typer.Argument(help="operator user name")]
PasswordStdin = Annotated[
    bool, typer.Option("--password-stdin", help="read the password from stdin (one line)")
]
JsonOption = Annotated[bool, typer.Option("--json", help="print one JSON object")]
DEFAULT_DB = Path("gridresponder.sqlite")


def _stdin_is_tty() -> bool:
    return sys.stdin.isatty()


def _read_password(name: str, password_stdin: bool) -> str:
    """The new password of ``name`` from stdin or a prompt, checked against the policy."""
    if password_stdin:
        line = sys.stdin.readline()
        if not line.strip("\r\n"):
            raise InputError("no password on stdin")
        password = line.rstrip("\r\n")
    elif not _stdin_is_tty():
        raise InputError("no terminal to prompt for a password; use --password-stdin")
    else:
        password = typer.prompt("Password", hide_input=True, confirmation_prompt=True)
    check_password(password, name)
    return password


@contextmanager
def _open_store(db: Path, *, create: bool = False) -> Iterator[EventStore]:
    """The store at ``db`` (``create``: may be a new file), closed afterwards."""
    from gridresponder.respond.events import StoreError
    from gridresponder.respond.store import EventStore as Store

    if not create:
        checks.input_file("--db", db)
    checks.sqlite_file("--db", db)
    try:
        store = Store.open(db)
    except StoreError as exc:
        raise InputError(str(exc)) from None
    try:
        yield store
    finally:
        store.close()


def _when(ts_s: float | None) -> str:
    if ts_s is None:
        return ""
    return datetime.fromtimestamp(ts_s, tz=UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


@users_app.command("add")
def users_add(
    name: NameArg, password_stdin: PasswordStdin = False, db: DbOption = DEFAULT_DB
) -> None:
    """Create an operator (the password is stored as a salted scrypt hash)."""
    checks.sqlite_file("--db", db)
    password = _read_password(name, password_stdin)
    with _open_store(db, create=True) as store:
        store.add_user(name, password)
    typer.echo(f"user {name!r} added to {db}")


@users_app.command("passwd")
def users_passwd(
    name: NameArg, password_stdin: PasswordStdin = False, db: DbOption = DEFAULT_DB
) -> None:
    """Set an operator's password (its sessions end: it logs in again)."""
    checks.input_file("--db", db)
    password = _read_password(name, password_stdin)
    with _open_store(db) as store:
        ended = store.set_password(name, password)
    typer.echo(f"password of {name!r} changed; {ended} session(s) ended")


@users_app.command("disable")
def users_disable(name: NameArg, db: DbOption = DEFAULT_DB) -> None:
    """Disable an operator: no login, and its sessions stop working at once."""
    with _open_store(db) as store:
        ended = store.disable_user(name)
    typer.echo(f"user {name!r} disabled; {ended} session(s) ended")


@users_app.command("enable")
def users_enable(name: NameArg, db: DbOption = DEFAULT_DB) -> None:
    """Let a disabled operator log in again."""
    with _open_store(db) as store:
        store.enable_user(name)
    typer.echo(f"user {name!r} enabled")


@users_app.command("delete")
def users_delete(name: NameArg, db: DbOption = DEFAULT_DB) -> None:
    """Delete an operator (its past decisions keep its name)."""
    with _open_store(db) as store:
        store.delete_user(name)
    typer.echo(f"user {name!r} deleted; its decisions keep its name")


@users_app.command("revoke")
def users_revoke(name: NameArg, db: DbOption = DEFAULT_DB) -> None:
    """End every session of an operator (log it out everywhere)."""
    with _open_store(db) as store:
        ended = store.revoke_sessions(name)
    typer.echo(f"{ended} session(s) of {name!r} ended")


@users_app.command("unlock")
def users_unlock(
    name: Annotated[str, typer.Argument(help="user name (or client address with --client)")],
    client: Annotated[bool, typer.Option("--client", help="NAME is a client address")] = False,
    db: DbOption = DEFAULT_DB,
) -> None:
    """Lift a login lockout early (it is kept in the lockout record)."""
    with _open_store(db) as store:
        lifted = store.unlock(name, "client" if client else "user")
    what = "client" if client else "user"
    typer.echo(f"{lifted} lockout(s) of {what} {name!r} lifted")


@users_app.command("list")
def users_list(db: DbOption = DEFAULT_DB, json_out: JsonOption = False) -> None:
    """List operators: disabled or not, live sessions, lockout."""
    with _open_store(db) as store:
        rows = store.user_list()
    if json_out:
        print_json({"users": [
            {"name": u.name, "created": u.created, "disabled": u.disabled,
             "sessions": u.sessions, "locked_until": u.locked_until}
            for u in rows
        ]})  # fmt: skip
        return
    from rich.table import Table
    from rich.text import Text

    table = Table("user", "state", "sessions", "locked until", "created")
    for u in rows:
        state = "disabled" if u.disabled else "enabled"
        table.add_row(Text(u.name), state, str(u.sessions), _when(u.locked_until), _when(u.created))
    console.print(table)


@users_app.command("lockouts")
def users_lockouts(
    db: DbOption = DEFAULT_DB,
    limit: Annotated[int, typer.Option(help="newest N")] = 50,
    json_out: JsonOption = False,
) -> None:
    """Recent login lockouts (user names and client addresses), newest first."""
    checks.count("--limit", limit, maximum=100_000)
    with _open_store(db) as store:
        rows = store.lockouts(limit=limit)
    if json_out:
        print_json({"lockouts": [
            {"id": x.id, "scope": x.scope, "key": x.key, "started": x.started,
             "until": x.until, "failures": x.failures, "ended": x.ended}
            for x in rows
        ]})  # fmt: skip
        return
    from rich.table import Table
    from rich.text import Text

    table = Table("id", "scope", "who", "failures", "started", "until", "lifted")
    for x in rows:
        table.add_row(str(x.id), x.scope, Text(x.key), str(x.failures), _when(x.started),
                      _when(x.until), _when(x.ended))  # fmt: skip
    console.print(table)


def _listen(host: str, port: int) -> socket.socket:
    """Resolve ``host`` and bind ``port`` now, so a bad name or a taken port is one line."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise InputError(f"--host {host!r}: cannot resolve it ({reason})") from None
    family, kind, proto, _, addr = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        raise InputError(
            f"--host/--port: cannot listen on {host} port {port} ({exc.strerror})"
        ) from None
    return sock


def hmi(
    db: DbOption = DEFAULT_DB,
    host: Annotated[str, typer.Option(help="address to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port (1-65535)")] = 8000,
    allowed_host: Annotated[
        list[str] | None,
        typer.Option(
            "--allowed-host",
            help="another Host name browsers reach the HMI by (repeatable; '*': any). "
            "Always allowed: the --host address, localhost, 127.0.0.1, [::1]",
        ),
    ] = None,
    cookie_secure: Annotated[
        bool | None,
        typer.Option(
            "--cookie-secure/--no-cookie-secure",
            help="mark the session cookie Secure (HTTPS only); default: on unless --host "
            "is loopback",
        ),
    ] = None,
) -> None:
    """Serve the operator HMI (FastAPI + uvicorn) over the event store."""
    checks.port("--port", port)
    checks.sqlite_file("--db", db)
    from gridresponder.hmi.config import host_key, is_loopback

    extra = tuple(allowed_host or ())
    for name in extra:
        try:
            host_key(name)
        except InputError as exc:
            raise InputError(f"--allowed-host: {exc}") from None
    secure = not is_loopback(host) if cookie_secure is None else cookie_secure
    sock = _listen(host, port)
    try:
        from gridresponder.hmi import create_app
        from gridresponder.respond.events import StoreError

        try:
            app = create_app(db, bind_host=host, allowed_hosts=extra, cookie_secure=secure)
        except StoreError as exc:
            raise InputError(str(exc)) from None
    except BaseException:
        sock.close()
        raise
    import uvicorn

    shown = f"[{host}]" if ":" in host else host
    console.print(f"GridResponder HMI on http://{shown}:{port} (event store {db})", markup=False)
    # proxy_headers off: a client must not pick its own address (login throttling) by header
    config = uvicorn.Config(app, host=host, port=port, log_level="info", proxy_headers=False)
    uvicorn.Server(config).run(sockets=[sock])


def register(app: typer.Typer) -> None:
    """Attach ``users`` and ``hmi`` to the main CLI app."""
    app.add_typer(users_app, name="users")
    app.command("hmi")(hmi)
