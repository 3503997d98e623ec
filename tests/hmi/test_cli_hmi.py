"""``gridresponder users ...`` and ``hmi`` (on a scratch Typer app, as cli/main.py does)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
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


def test_users_add_prompt_and_duplicate(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(commands_hmi, "_stdin_is_tty", lambda: True)  # as if typed at a terminal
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


# -- the real entry point: one-line errors, exit code 2, nothing printed first ----------------
def cli(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gridresponder.cli.main", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        stdin=None if stdin is not None else subprocess.DEVNULL,
    )


def one_line_error(p: subprocess.CompletedProcess[str], message: str) -> None:
    """Exit code 2, nothing on stdout, and one ``error: ...`` line on stderr with ``message``."""
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert p.stdout == ""
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], lines


def test_users_add_without_tty_is_one_line(tmp_path: Path) -> None:
    db = tmp_path / "gr.sqlite"
    p = cli("users", "add", "erin", "--db", str(db))
    one_line_error(p, "no terminal to prompt for a password; use --password-stdin")
    assert not db.exists() or EventStore.open(db).users() == []


def test_users_add_policy_is_one_line(tmp_path: Path) -> None:
    db = tmp_path / "gr.sqlite"
    p = cli("users", "add", "erin", "--password-stdin", "--db", str(db), stdin="password1\n")
    one_line_error(p, "password is one of the commonest passwords; choose another")
    p = cli("users", "add", "erin", "--password-stdin", "--db", str(db), stdin="\n")
    one_line_error(p, "no password on stdin")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--host", "no-such-host.invalid"), "--host 'no-such-host.invalid': cannot resolve it"),
        (("--host", "bad host name"), "--host 'bad host name': cannot resolve it"),
        (("--host", "192.0.2.1"), "--host/--port: cannot listen on 192.0.2.1 port"),
        (("--port", "0"), "--port must be a TCP port in 1..65535, got 0"),
        (("--port", "70000"), "--port must be a TCP port in 1..65535, got 70000"),
        (("--allowed-host", "a/b"), "--allowed-host: allowed host 'a/b' is not a host name"),
    ],
)
def test_hmi_bad_input_is_one_line_exit_2(
    tmp_path: Path, args: tuple[str, ...], message: str
) -> None:
    p = cli("hmi", "--db", str(tmp_path / "gr.sqlite"), *args)
    one_line_error(p, message)
    assert "Uvicorn" not in p.stderr and "GridResponder HMI on" not in p.stdout


def test_hmi_port_in_use_is_one_line(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        p = cli("hmi", "--db", str(tmp_path / "gr.sqlite"), "--port", str(port))
    one_line_error(p, f"--host/--port: cannot listen on 127.0.0.1 port {port}")
    assert "in use" in p.stderr


def test_hmi_serves_with_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The options reach create_app; the bound socket is what uvicorn serves."""
    import uvicorn

    got: dict[str, object] = {}

    def fake_run(self: uvicorn.Server, sockets: list[socket.socket]) -> None:
        got["app"], got["sockets"] = self.config.app, sockets

    monkeypatch.setattr(uvicorn.Server, "run", fake_run)
    db = tmp_path / "gr.sqlite"
    args = ["hmi", "--db", str(db), "--port", "0", "--allowed-host", "hmi.example"]
    r = CliRunner().invoke(make_app(), args)
    assert isinstance(r.exception, InputError)  # port 0 is refused
    r = CliRunner().invoke(
        make_app(), ["hmi", "--db", str(db), "--port", "18765", "--allowed-host", "hmi.example"]
    )
    assert r.exit_code == 0, r.output
    assert "GridResponder HMI on http://127.0.0.1:18765" in r.output
    settings = got["app"].state.settings  # type: ignore[attr-defined]
    assert "hmi.example" in settings.host_names() and settings.cookie_secure is False
    (sock,) = got["sockets"]  # type: ignore[misc]
    assert sock.getsockname()[1] == 18765
    sock.close()
    r = CliRunner().invoke(
        make_app(), ["hmi", "--db", str(db), "--port", "18766", "--host", "0.0.0.0"]
    )
    assert r.exit_code == 0, r.output
    assert got["app"].state.settings.cookie_secure is True  # type: ignore[attr-defined]
    got["sockets"][0].close()  # type: ignore[index]
    r = CliRunner().invoke(
        make_app(),
        ["hmi", "--db", str(db), "--port", "18767", "--host", "0.0.0.0", "--no-cookie-secure"],
    )
    assert got["app"].state.settings.cookie_secure is False  # type: ignore[attr-defined]
    got["sockets"][0].close()  # type: ignore[index]


# -- account management ------------------------------------------------------------------------
def invoke(*args: str, stdin: str | None = None) -> object:
    return CliRunner().invoke(make_app(), list(args), input=stdin)


def test_users_lifecycle(tmp_path: Path) -> None:
    db = str(tmp_path / "gr.sqlite")
    for name, pw in (("frank", "frank's long password"), ("gina", "gina's long password")):
        r = invoke("users", "add", name, "--password-stdin", "--db", db, stdin=pw + "\n")
        assert r.exit_code == 0, r.output  # type: ignore[attr-defined]
    store = EventStore.open(db)
    token, _ = store.create_session("frank")
    r = invoke("users", "disable", "frank", "--db", db)
    assert "user 'frank' disabled; 1 session(s) ended" in r.output  # type: ignore[attr-defined]
    assert store.session(token) is None and not store.verify_user("frank", "frank's long password")
    r = invoke("users", "list", "--db", db, "--json")
    listed = json.loads(r.output)["users"]  # type: ignore[attr-defined]
    assert [(u["name"], u["disabled"]) for u in listed] == [("frank", True), ("gina", False)]
    assert "enabled" in invoke("users", "enable", "frank", "--db", db).output  # type: ignore[attr-defined]
    assert store.verify_user("frank", "frank's long password")
    r = invoke(
        "users", "passwd", "frank", "--password-stdin", "--db", db, stdin="a brand new one\n"
    )
    assert r.exit_code == 0 and "password of 'frank' changed" in r.output  # type: ignore[attr-defined]
    assert store.verify_user("frank", "a brand new one")
    tokens = [store.create_session("gina")[0] for _ in range(2)]
    r = invoke("users", "revoke", "gina", "--db", db)
    assert "2 session(s) of 'gina' ended" in r.output  # type: ignore[attr-defined]
    assert all(store.session(t) is None for t in tokens)
    r = invoke("users", "delete", "gina", "--db", db)
    assert r.exit_code == 0 and store.users() == ["frank"]  # type: ignore[attr-defined]
    r = invoke("users", "delete", "gina", "--db", db)
    assert "no user 'gina'" in str(r.exception)  # type: ignore[attr-defined]
    table = invoke("users", "list", "--db", db).output  # type: ignore[attr-defined]
    assert "frank" in table and "gina" not in table
    store.close()


def test_users_lockouts_and_unlock(tmp_path: Path) -> None:
    from gridresponder.respond.store_auth import LoginPolicy

    db = tmp_path / "gr.sqlite"
    store = EventStore.open(db)
    store.add_user("hank", "hank's long password")
    policy = LoginPolicy(max_user_failures=2)
    for _ in range(2):
        store.check_login("hank", "wrong password", "10.9.8.7", policy)
    r = invoke("users", "lockouts", "--db", str(db), "--json")
    (lock,) = json.loads(r.output)["lockouts"]  # type: ignore[attr-defined]
    assert (lock["scope"], lock["key"], lock["failures"]) == ("user", "hank", 2)
    assert "hank" in invoke("users", "lockouts", "--db", str(db)).output  # type: ignore[attr-defined]
    r = invoke("users", "unlock", "hank", "--db", str(db))
    assert "1 lockout(s) of user 'hank' lifted" in r.output  # type: ignore[attr-defined]
    assert store.login_retry_after_s("hank", "10.9.8.7") == 0
    store.close()


def test_account_commands_need_an_existing_store(tmp_path: Path) -> None:
    missing = tmp_path / "missing.sqlite"
    for args in (["disable", "x"], ["list"], ["revoke", "x"], ["passwd", "x", "--password-stdin"]):
        r = invoke("users", *args, "--db", str(missing), stdin="long enough pw\n")
        assert isinstance(r.exception, InputError) and "does not exist" in str(r.exception)  # type: ignore[attr-defined]
    assert not missing.exists()
