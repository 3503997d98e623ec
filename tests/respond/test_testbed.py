"""The testbed starts everything on loopback and shuts it all down (threads, sockets)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

from gridresponder.cli.commands_respond import serve_hmi_thread
from gridresponder.respond.store import EventStore
from gridresponder.respond.testbed import TestbedConfig, run_testbed

CLI = str(Path(sys.executable).with_name("gridresponder"))


def test_testbed_runs_for_duration_and_leaves_no_thread(tmp_path: Path) -> None:
    before = {t.ident for t in threading.enumerate()}
    db = tmp_path / "tb.sqlite"
    seen: dict[str, object] = {}

    def ready(url: str, password: str | None) -> None:
        seen["url"], seen["password"] = url, password
        with urllib.request.urlopen(url + "login", timeout=5) as r:  # noqa: S310 - loopback
            seen["status"] = r.status

    cfg = TestbedConfig(
        db=db,
        speed_s_per_hour=0.02,
        duration_s=6.0,
        port=0,
        base_port=0,
        use_detector=False,
        policy="search",
    )
    out = run_testbed(cfg, threading.Event(), serve_hmi=serve_hmi_thread, on_ready=ready)
    assert seen["status"] == 200 and str(seen["url"]).startswith("http://127.0.0.1:")
    assert isinstance(seen["password"], str)
    store = EventStore.open(db)
    assert store.verify_user("operator", str(seen["password"]))
    assert out["hours_done"] >= 1
    time.sleep(0.2)
    left = [t for t in threading.enumerate() if t.ident not in before and t.is_alive()]
    assert not left, left


@pytest.mark.skipif(not os.path.exists(CLI), reason="gridresponder script not installed")
def test_testbed_cli_stops_on_sigint(tmp_path: Path) -> None:
    cmd = [CLI, "testbed", "--speed", "0.05", "--port", "0", "--dnp3-port", "0"]
    cmd += ["--db", str(tmp_path / "tb.sqlite"), "--json", "--policy", "search"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        line = ""
        assert proc.stderr is not None
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if "HMI at" in line or not line:
                break
        assert "HMI at http://127.0.0.1:" in line
        time.sleep(2.0)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    assert '"hours_done"' in out
