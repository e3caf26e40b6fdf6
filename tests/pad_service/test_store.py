"""The SQLite store: events and telemetry survive a restart, filters, downsampling, retention."""

from __future__ import annotations

import sqlite3

from pad_service.store import Severity, Store

T0_S = 1_700_000_000.0


def test_events_survive_reopening_and_filter(tmp_path):
    s = Store(tmp_path)
    for i in range(10):
        s.add_event(stamp_s=T0_S + i, kind="state" if i % 2 else "session", message=f"e{i}", severity=Severity.INFO, data={"i": i})
    s.close()
    s = Store(tmp_path)
    all_ = s.events()
    assert [e["message"] for e in all_] == [f"e{i}" for i in range(10)]
    assert all_[3]["data"] == {"i": 3}
    assert [e["message"] for e in s.events(kind="state")] == ["e1", "e3", "e5", "e7", "e9"]
    assert [e["message"] for e in s.events(after_id=all_[7]["id"])] == ["e8", "e9"]
    assert [e["message"] for e in s.events(since_s=T0_S + 8)] == ["e8", "e9"]
    assert [e["message"] for e in s.events(limit=3)] == ["e7", "e8", "e9"]
    mode = sqlite3.connect(str(tmp_path / "pad.db")).execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"


def test_telemetry_is_thinned_evenly_to_the_limit(tmp_path):
    s = Store(tmp_path)
    for i in range(1000):
        s.add_telemetry(stamp_s=T0_S + i, row={"total_power_w": i / 100})
    rows = s.telemetry(since_s=T0_S + 500, limit=50)
    assert len(rows) == 50
    assert rows[0]["stamp_s"] == T0_S + 500
    gaps = {round(b["stamp_s"] - a["stamp_s"]) for a, b in zip(rows, rows[1:])}
    assert gaps == {10}


def test_retention_deletes_old_rows(tmp_path):
    s = Store(tmp_path, retention_s=100.0)
    s.add_event(stamp_s=T0_S, kind="x", message="old")
    s.add_telemetry(stamp_s=T0_S, row={})
    s.add_event(stamp_s=T0_S + 150, kind="x", message="new")
    assert s.prune(T0_S + 150) == 2
    assert [e["message"] for e in s.events()] == ["new"]
    assert s.count("telemetry") == 0


def test_row_cap_keeps_the_newest(tmp_path):
    s = Store(tmp_path, max_rows=50)
    for i in range(120):
        s.add_event(stamp_s=T0_S + i, kind="flood", message=f"e{i}")
    s.prune(T0_S + 120)
    msgs = [e["message"] for e in s.events(limit=1000)]
    assert len(msgs) == 50 and msgs[-1] == "e119" and msgs[0] == "e70"
