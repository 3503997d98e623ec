"""Reliability: SIGKILL the engine mid-day, restart it, and lose no decision."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gridresponder.respond.store import EventStore

CLI = str(Path(sys.executable).with_name("gridresponder"))


def _start(db: Path, tmp: Path) -> subprocess.Popen[bytes]:
    cmd = [CLI, "run", "--case", "wscc9", "--scenario", "dos-battery1", "--db", str(db)]
    cmd += ["--decision-timeout", "0.4", "--policy", "search", "--report", str(tmp / "rep")]
    cmd += ["--json"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)


def _decide(store: EventStore, run_id: int, approved: list[int], rejected: list[int]) -> None:
    for r in store.pending(run_id):
        if len(approved) <= len(rejected):
            store.decide(r.id, True, "alice")
            approved.append(r.id)
        else:
            store.decide(r.id, False, "alice", f"not now ({r.device})")
            rejected.append(r.id)


@pytest.mark.skipif(not os.path.exists(CLI), reason="gridresponder script not installed")
def test_sigkill_mid_day_then_resume_loses_nothing(tmp_path: Path) -> None:
    db = tmp_path / "resume.sqlite"
    store = EventStore.open(db)
    approved: list[int] = []
    rejected: list[int] = []
    proc = _start(db, tmp_path)
    try:
        deadline = time.monotonic() + 90
        killed_at = None
        while time.monotonic() < deadline and proc.poll() is None:
            run = store.latest_run()
            if run is not None:
                _decide(store, run.id, approved, rejected)
                if run.current_hour >= 10 and approved and rejected:
                    proc.send_signal(signal.SIGKILL)
                    proc.wait(10)
                    killed_at = run.current_hour
                    break
            time.sleep(0.05)
        assert killed_at is not None, "the engine finished before it could be killed"
        run = store.latest_run()
        assert run is not None and run.status == "running" and run.current_hour < 24
        proc = _start(db, tmp_path)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            _decide(store, run.id, approved, rejected)
            time.sleep(0.05)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    run = store.run(run.id)
    assert run.status == "finished" and run.current_hour == 24
    done = [e.hour for e in store.events(run.id, "report") if e.payload.get("msg") == "hour done"]
    assert sorted(done) == list(range(24))
    down = {"Battery 1"}  # under DoS: its commands are never delivered
    for rid in approved:
        rec = store.recommendation(rid)
        delivered = [c for c in store.commands(rid) if c.delivered]
        if rec.status == "approved":  # still retried: only a device cut off by the DoS
            assert rec.device in down and not delivered and rec.hour >= 6, rec
        else:
            assert rec.status == "applied", rec
            assert len(delivered) == 1, (rec, delivered)
    fb = {f.rec_id: f for f in store.feedback_rows()}
    for rid in rejected:
        assert rid in fb and fb[rid].reason.startswith("not now")
        assert store.recommendation(rid).status == "rejected"
    store.close()
