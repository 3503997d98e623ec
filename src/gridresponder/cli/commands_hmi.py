"""``gridresponder users add`` and ``gridresponder hmi``: operator accounts and the web HMI."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from gridresponder.cli._common import console
from gridresponder.errors import InputError

if TYPE_CHECKING:
    from gridresponder.respond.store import EventStore

users_app = typer.Typer(help="Operator accounts of the HMI.", no_args_is_help=True)

DbOption = Annotated[Path, typer.Option("--db", help="event store (SQLite file)")]


def _open_store(db: Path) -> EventStore:
    from gridresponder.respond.events import StoreError
    from gridresponder.respond.store import EventStore as Store

    try:
        return Store.open(db)
    except StoreError as exc:
        raise InputError(str(exc)) from None


@users_app.command("add")
def users_add(
    name: Annotated[str, typer.Argument(help="operator user name")],
    password_stdin: Annotated[
        bool, typer.Option("--password-stdin", help="read the password from stdin (one line)")
    ] = False,
    db: DbOption = Path("gridresponder.sqlite"),
) -> None:
    """Create an operator (the password is stored as a salted scrypt hash)."""
    if password_stdin:
        password = sys.stdin.readline().rstrip("\r\n")
    else:
        password = typer.prompt("Password", hide_input=True, confirmation_prompt=True)
    store = _open_store(db)
    try:
        store.add_user(name, password)
    finally:
        store.close()
    console.print(f"user {name!r} added to {db}")


def hmi(
    db: DbOption = Path("gridresponder.sqlite"),
    host: Annotated[str, typer.Option(help="address to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port", min=1, max=65535)] = 8000,
) -> None:
    """Serve the operator HMI (FastAPI + uvicorn) over the event store."""
    import uvicorn

    from gridresponder.hmi import create_app
    from gridresponder.respond.events import StoreError

    try:
        app = create_app(db)
    except StoreError as exc:
        raise InputError(str(exc)) from None
    console.print(f"GridResponder HMI on http://{host}:{port} (event store {db})")
    uvicorn.run(app, host=host, port=port, log_level="info")


def register(app: typer.Typer) -> None:
    """Attach ``users`` and ``hmi`` to the main CLI app."""
    app.add_typer(users_app, name="users")
    app.command("hmi")(hmi)
