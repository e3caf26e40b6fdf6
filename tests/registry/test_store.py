"""The SQLite record store: records, history, persistence across reopen, WAL, DSNs."""

from __future__ import annotations

import sqlite3

import pytest

from protocol.messages import PadState, PadStatus, StatusSample, default_pad_info
from registry.errors import StorageError
from registry.store import SqliteStore, open_store


def _status(pad_id: str, seq: int, state: PadState = PadState.READY) -> PadStatus:
    ready = state is PadState.READY
    return PadStatus(pad_id=pad_id, seq=seq, stamp_s=1000.0 + seq, state=state, ready=ready,
                     reasons=[] if ready else ["warming"])


def test_upsert_keeps_first_seen_and_advances_last_seen(tmp_path):
    with SqliteStore(tmp_path / "r.db") as st:
        st.upsert_info(default_pad_info("a", name="first"), 100.0)
        st.upsert_info(default_pad_info("a", name="renamed"), 150.0)
        rec = st.get("a")
    assert rec is not None
    assert rec.info.name == "renamed"
    assert rec.first_seen_s == 100.0 and rec.last_seen_s == 150.0
    assert rec.online and rec.last_status is None


def test_status_and_online_flag_are_stored(tmp_path):
    with SqliteStore(tmp_path / "r.db") as st:
        st.upsert_info(default_pad_info("a"), 100.0)
        st.update_status("a", _status("a", 7, PadState.WARMING), 120.0)
        st.set_online("a", False, 130.0)
        rec = st.get("a")
        st.update_status("ghost", _status("ghost", 1), 1.0)  # unknown pad: no row appears
        assert st.get("ghost") is None
    assert rec.last_status is not None and rec.last_status.seq == 7 and rec.last_status.state is PadState.WARMING
    assert not rec.online and rec.last_seen_s == 130.0


def test_records_history_and_everything_survive_reopen(tmp_path):
    path = tmp_path / "r.db"
    with SqliteStore(path) as st:
        for pid in ("b", "a"):
            st.upsert_info(default_pad_info(pid), 10.0)
            st.update_status(pid, _status(pid, 3), 11.0)
        for i in range(5):
            st.append_history("a", StatusSample(stamp_s=20.0 + i, state=PadState.READY, ready=True))
        st.append_history("a", StatusSample(stamp_s=30.0, state=PadState.READY, ready=False, online=False))
    with SqliteStore(path) as st:
        assert [r.pad_id for r in st.records()] == ["a", "b"]
        assert st.get("b").last_status.seq == 3
        hist = st.history("a")
        assert [s.stamp_s for s in hist] == [20.0, 21.0, 22.0, 23.0, 24.0, 30.0]
        assert hist[-1].online is False and hist[0].online is True
        assert [s.stamp_s for s in st.history("a", limit=2)] == [24.0, 30.0]
        assert [s.stamp_s for s in st.history("a", since_s=23.0)] == [23.0, 24.0, 30.0]
        assert st.history("b") == []


def test_journal_is_wal(tmp_path):
    with SqliteStore(tmp_path / "r.db") as st:
        assert st.journal_mode == "wal"


def test_mark_all_offline_counts_and_clears(tmp_path):
    with SqliteStore(tmp_path / "r.db") as st:
        st.upsert_info(default_pad_info("a"), 1.0)
        st.upsert_info(default_pad_info("b"), 1.0)
        st.set_online("b", False, 2.0)
        assert st.mark_all_offline() == 1
        assert not any(r.online for r in st.records())


def test_batch_commits_together_and_rolls_back_on_error(tmp_path):
    with SqliteStore(tmp_path / "r.db") as st:
        with st.batch():
            st.upsert_info(default_pad_info("a"), 1.0)
            st.upsert_info(default_pad_info("b"), 1.0)
        with pytest.raises(RuntimeError):
            with st.batch():
                st.upsert_info(default_pad_info("c"), 1.0)
                raise RuntimeError("boom")
        assert [r.pad_id for r in st.records()] == ["a", "b"]


def test_a_reader_sees_committed_writes_while_the_writer_is_open(tmp_path):
    path = tmp_path / "r.db"
    with SqliteStore(path) as st:
        st.upsert_info(default_pad_info("a"), 1.0)
        other = sqlite3.connect(path)
        try:
            assert other.execute("SELECT count(*) FROM pads").fetchone()[0] == 1
        finally:
            other.close()


def test_corrupt_record_is_a_storage_error_naming_the_pad(tmp_path):
    path = tmp_path / "r.db"
    with SqliteStore(path) as st:
        st.upsert_info(default_pad_info("a"), 1.0)
    con = sqlite3.connect(path)
    con.execute("UPDATE pads SET info_json = '{\"bad\": 1}'")
    con.commit()
    con.close()
    with SqliteStore(path) as st, pytest.raises(StorageError, match="'a'"):
        st.get("a")


def test_open_store_dsns(tmp_path):
    # tmp_path is absolute, so this is sqlite:///ABS/PATH
    with open_store(dsn=f"sqlite://{tmp_path}/x.db") as st:
        assert isinstance(st, SqliteStore) and st.path == f"{tmp_path}/x.db"
    with open_store(db=tmp_path / "y.db") as st:
        assert st.path.endswith("y.db")
    with pytest.raises(StorageError, match="PostgreSQL backend is not implemented"):
        open_store(dsn="postgresql://u:secret@db.example/fleet")
    with pytest.raises(StorageError, match="unknown scheme"):
        open_store(dsn="mysql://x")
    with pytest.raises(StorageError, match="not both"):
        open_store(db="a.db", dsn="sqlite:///b.db")


def test_postgres_error_does_not_echo_the_password():
    with pytest.raises(StorageError) as ei:
        open_store(dsn="postgresql://u:secret@db.example/fleet")
    assert "secret" not in str(ei.value)


def test_unopenable_path_is_a_storage_error(tmp_path):
    (tmp_path / "dir.db").mkdir()
    with pytest.raises(StorageError, match="cannot open"):
        SqliteStore(tmp_path / "dir.db")


def test_prune_history_deletes_only_old_samples(tmp_path):
    with SqliteStore(tmp_path / "r.db") as st:
        st.upsert_info(default_pad_info("a"), 1.0)
        for t in (10.0, 20.0, 30.0):
            st.append_history("a", StatusSample(stamp_s=t, state=PadState.READY, ready=True))
        assert st.prune_history(25.0) == 2
        assert [s.stamp_s for s in st.history("a")] == [30.0]


def test_statuses_before_the_info_start_the_history_when_the_info_comes(tmp_path):
    """A pad's statuses can arrive before its geometry: the history must start with the state the
    pad was in when the registry learned it, not with the next change (a READY pad that faults at
    once would otherwise have a history of FAULT alone)."""
    from protocol.trust import Verified
    from registry.service import Registry, RegistryConfig
    from sim.testing.fleet import make_fleet

    def verified(st):  # what the registry's verifier hands on (its checks are tests/security's business)
        return Verified(st, None, "e0e0e0e0", st.seq, st.stamp_s, b"")

    with SqliteStore(tmp_path / "r.db") as st:
        reg = Registry(RegistryConfig(), st, credentials=make_fleet(tmp_path / "fleet").credentials("registry", "registry"))
        reg._apply_status(verified(_status("a", 1)))            # no info yet: kept, not sampled
        reg._drain_writes()
        assert st.history("a", None, 10) == []
        reg._set_info(default_pad_info("a"))
        reg._apply_status(verified(_status("a", 2, PadState.FAULT)))
        reg._drain_writes()
        states = [s.state for s in st.history("a", None, 10)]
    assert states == [PadState.READY, PadState.FAULT]
