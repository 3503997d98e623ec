"""``gridresponder users add`` (registered on a scratch Typer app, as cli/main.py will)."""

from __future__ import annotations

from pathlib import Path

import typer
from typer.testing import CliRunner

from gridresponder.cli import commands_hmi
from gridresponder.errors import InputError
from gridresponder.respond.store import EventStore


def make_app() -> typer.Typer:
    app = typer.Typer()
    commands_hmi.register(app)
    return app


def test_users_add_password_stdin(tmp_path: Path) -> None:
    db = tmp_path / "gr.sqlite"
    r = CliRunner().invoke(
        make_app(),
        ["users", "add", "bob", "--password-stdin", "--db", str(db)],
        input="s3cret-password\n",
    )
    assert r.exit_code == 0, r.output
    assert "bob" in r.output
    store = EventStore.open(db)
    assert store.verify_user("bob", "s3cret-password")
    store.close()


def test_users_add_prompt_and_duplicate(tmp_path: Path) -> None:
    db = tmp_path / "gr.sqlite"
    app = make_app()
    r = CliRunner().invoke(
        app, ["users", "add", "carol", "--db", str(db)], input="long password\nlong password\n"
    )
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(
        app,
        ["users", "add", "carol", "--password-stdin", "--db", str(db)],
        input="another password\n",
    )
    assert isinstance(r.exception, InputError) and "already exists" in str(r.exception)
    r = CliRunner().invoke(
        app, ["users", "add", "dave", "--password-stdin", "--db", str(db)], input="short\n"
    )
    assert isinstance(r.exception, InputError)


def test_bad_db_is_input_error(tmp_path: Path) -> None:
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"junk" * 1000)
    r = CliRunner().invoke(
        make_app(),
        ["users", "add", "x", "--password-stdin", "--db", str(junk)],
        input="long password\n",
    )
    assert isinstance(r.exception, InputError)


def test_hmi_help() -> None:
    r = CliRunner().invoke(make_app(), ["hmi", "--help"])
    assert r.exit_code == 0 and "--port" in r.output and "--db" in r.output
