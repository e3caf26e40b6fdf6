"""The record store on both backends (the same tests on SQLite and on a real PostgreSQL server):
records, history, persistence across reopen, idempotent writes from two replicas, retention,
"ready near a point"; then what only one backend has (WAL, DSNs, migrations, errors)."""

from __future__ import annotations

import sqlite3
import threading

import psycopg
import pytest

from protocol.messages import PadState, PadStatus, StatusSample, default_pad_info
from registry.errors import StorageError
from registry.geo import great_circle_m, offset_deg
from registry.pg import MIGRATION_LOCK, PostgresStore, migrations
from registry.backends import open_store
from registry.store import STORE_SCHEMA_VERSION, SqliteStore, bounding_box

HOME = (48.0803, 11.6380)
EPOCH = "e0e0e0e0"


def _status(pad_id: str, seq: int, state: PadState = PadState.READY) -> PadStatus:
    ready = state is PadState.READY
    return PadStatus(pad_id=pad_id, seq=seq, stamp_s=1000.0 + seq, state=state, ready=ready,
                     reasons=[] if ready else ["warming"])


def _info_at(pad_id: str, north_m: float, east_m: float):
    info = default_pad_info(pad_id)
    lat, lon = offset_deg(*HOME, north_m, east_m)
    return info.model_copy(update={"site": info.site.model_copy(update={"lat_deg": lat, "lon_deg": lon})})


def _sample(t: float, state: PadState = PadState.READY, online: bool = True) -> StatusSample:
    return StatusSample(stamp_s=t, state=state, ready=state is PadState.READY and online, online=online)


# -- both backends ---------------------------------------------------------------------------

def test_upsert_keeps_first_seen_and_advances_last_seen(store_factory):
    with store_factory() as st:
        st.upsert_info(default_pad_info("a", name="first"), 100.0)
        st.upsert_info(default_pad_info("a", name="renamed"), 150.0)
        st.upsert_info(default_pad_info("a", name="renamed"), 120.0)  # a replica that is behind
        rec = st.get("a")
    assert rec is not None
    assert rec.info.name == "renamed"
    assert rec.first_seen_s == 100.0 and rec.last_seen_s == 150.0
    assert rec.online and rec.last_status is None


def test_status_and_online_flag_are_stored(store_factory):
    with store_factory() as st:
        st.upsert_info(default_pad_info("a"), 100.0)
        st.update_status("a", _status("a", 7, PadState.WARMING), 120.0)
        st.set_online("a", False, 130.0)
        rec = st.get("a")
        st.update_status("ghost", _status("ghost", 1), 1.0)  # unknown pad: no row appears
        assert st.get("ghost") is None
    assert rec.last_status is not None and rec.last_status.seq == 7 and rec.last_status.state is PadState.WARMING
    assert not rec.online and rec.last_seen_s == 130.0


def test_an_older_status_of_the_same_boot_never_replaces_a_newer_one(store_factory):
    with store_factory() as st:
        st.upsert_info(default_pad_info("a"), 1.0)
        st.update_status("a", _status("a", 9), 10.0, (EPOCH, 9))
        st.update_status("a", _status("a", 8, PadState.FAULT), 11.0, (EPOCH, 8))  # the slower replica
        assert st.get("a").last_status.seq == 9
        st.update_status("a", _status("a", 9), 10.5, (EPOCH, 9))  # the same status: the row is left alone
        assert st.get("a").last_seen_s == 10.0
        st.update_status("a", _status("a", 1, PadState.FAULT), 12.0, ("f1f1f1f1", 1))  # the pad rebooted
        assert st.get("a").last_status.state is PadState.FAULT


def test_records_history_and_everything_survive_reopen(store_factory):
    with store_factory() as st:
        for pid in ("b", "a"):
            st.upsert_info(default_pad_info(pid), 10.0)
            st.update_status(pid, _status(pid, 3), 11.0)
        for i in range(5):
            st.append_history("a", _sample(20.0 + i))
        st.append_history("a", _sample(30.0, online=False))
    with store_factory() as st:
        assert [r.pad_id for r in st.records()] == ["a", "b"]
        assert st.get("b").last_status.seq == 3
        hist = st.history("a")
        assert [s.stamp_s for s in hist] == [20.0, 21.0, 22.0, 23.0, 24.0, 30.0]
        assert hist[-1].online is False and hist[0].online is True
        assert [s.stamp_s for s in st.history("a", limit=2)] == [24.0, 30.0]
        assert [s.stamp_s for s in st.history("a", since_s=23.0)] == [23.0, 24.0, 30.0]
        assert st.history("b") == []


def test_the_same_status_seen_by_two_replicas_is_one_history_row(store_factory):
    """Two stores on one database stand for two replicas, each writing what it saw from its
    own thread at the same time."""
    a, b = store_factory(), store_factory()
    a.upsert_info(default_pad_info("p"), 1.0)
    stored: dict[str, int] = {}

    def replica(name, st, stamp_offset_s):
        n = 0
        for seq in range(200):
            with st.batch():
                n += st.append_history("p", _sample(100.0 + seq + stamp_offset_s), (EPOCH, seq))
        n += st.append_history("p", _sample(400.0 + stamp_offset_s, online=False), (EPOCH, 199))
        stored[name] = n

    threads = [threading.Thread(target=replica, args=("a", a, 0.0)), threading.Thread(target=replica, args=("b", b, 0.01))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert stored["a"] + stored["b"] == 201
    assert len(a.history("p", limit=1000)) == 201
    assert a.history("p", limit=1)[0].online is False
    # samples with no status version (records from before a restart) are never merged
    assert a.append_history("p", _sample(500.0)) and b.append_history("p", _sample(500.0))
    assert a.size().history_rows == 203


def test_mark_all_offline_counts_and_clears(store_factory):
    with store_factory() as st:
        st.upsert_info(default_pad_info("a"), 1.0)
        st.upsert_info(default_pad_info("b"), 1.0)
        st.set_online("b", False, 2.0)
        assert st.mark_all_offline() == 1
        assert not any(r.online for r in st.records())


def test_batch_commits_together_and_rolls_back_on_error(store_factory):
    with store_factory() as st:
        with st.batch():
            st.upsert_info(default_pad_info("a"), 1.0)
            st.upsert_info(default_pad_info("b"), 1.0)
        with pytest.raises(RuntimeError):
            with st.batch():
                st.upsert_info(default_pad_info("c"), 1.0)
                raise RuntimeError("boom")
        assert [r.pad_id for r in st.records()] == ["a", "b"]


def test_a_second_connection_sees_committed_writes(store_factory):
    writer, reader = store_factory(), store_factory()
    writer.upsert_info(default_pad_info("a"), 1.0)
    assert [r.pad_id for r in reader.records()] == ["a"]
    with writer.batch():
        writer.upsert_info(default_pad_info("b"), 1.0)
        assert [r.pad_id for r in reader.records()] == ["a"]  # not before the commit
    assert [r.pad_id for r in reader.records()] == ["a", "b"]


def test_prune_history_deletes_only_old_samples_in_batches(store_factory):
    with store_factory() as st:
        st.upsert_info(default_pad_info("a"), 1.0)
        for t in range(30):
            st.append_history("a", _sample(float(t)), (EPOCH, t))
        assert st.prune_history(25.0, batch_rows=7) == 25
        assert [s.stamp_s for s in st.history("a")] == [25.0, 26.0, 27.0, 28.0, 29.0]
        assert st.prune_history(25.0) == 0
        with pytest.raises(StorageError, match="batch_rows"):
            st.prune_history(25.0, batch_rows=0)


def test_ready_near_is_nearest_first_within_the_radius_fresh_ready_and_online(store_factory):
    # (north, east) metres from HOME; "far" is outside 5 km, "stale" and "warm" are not ready
    layout = {"n1": (1000, 0), "e3": (0, 3000), "sw2": (-1414, -1414), "far": (0, 7000),
              "stale": (100, 100), "warm": (200, 0), "off": (300, 0)}
    with store_factory() as st:
        for pid, (n, e) in layout.items():
            st.upsert_info(_info_at(pid, n, e), 1.0)
            state = PadState.WARMING if pid == "warm" else PadState.READY
            st.update_status(pid, _status(pid, 1, state), 5.0 if pid == "stale" else 50.0, (EPOCH, 1))
        st.set_online("off", False, 60.0)
        got = st.ready_near(*HOME, radius_m=5000.0, limit=10, status_after_s=40.0)
        assert [r.pad_id for r in got] == ["n1", "sw2", "e3"]
        for r in got:
            expect = great_circle_m(*HOME, r.info.site.lat_deg, r.info.site.lon_deg)
            assert r.distance_m == pytest.approx(expect, rel=1e-9)
        assert [r.pad_id for r in st.ready_near(*HOME, radius_m=5000.0, limit=2, status_after_s=40.0)] == ["n1", "sw2"]
        assert [r.pad_id for r in st.ready_near(*HOME, radius_m=8000.0, limit=10, status_after_s=0.0)] == \
            ["stale", "n1", "sw2", "e3", "far"]


def test_bounding_box_holds_the_circle_and_gives_up_at_poles_and_the_antimeridian():
    lat_min, lat_max, lon_min, lon_max = bounding_box(*HOME, 5000.0)
    for bearing_n, bearing_e in ((5000, 0), (-5000, 0), (0, 4999), (0, -4999), (3535, 3535)):
        lat, lon = offset_deg(*HOME, bearing_n, bearing_e)
        assert lat_min <= lat <= lat_max and lon_min <= lon <= lon_max
    assert lat_max - lat_min < 0.1
    assert bounding_box(89.99, 0.0, 5000.0) is None
    assert bounding_box(0.0, 179.99, 5000.0) is None


def test_corrupt_record_is_a_storage_error_naming_the_pad(store_factory, backend):
    with store_factory() as st:
        st.upsert_info(default_pad_info("a"), 1.0)
    bad = "UPDATE pads SET info_json = '{\"bad\": 1}'"
    if backend.startswith("sqlite"):
        con = sqlite3.connect(backend[len("sqlite://"):])
        con.execute(bad)
        con.commit()
        con.close()
    else:
        with psycopg.connect(backend, autocommit=True) as con:
            con.execute(bad)
    with store_factory() as st, pytest.raises(StorageError, match="'a'"):
        st.get("a")


def test_size_counts_rows_and_bytes(store_factory):
    with store_factory() as st:
        empty = st.size()
        st.upsert_info(default_pad_info("a"), 1.0)
        for t in range(500):
            st.append_history("a", _sample(float(t)), (EPOCH, t))
        full = st.size()
    assert (empty.pads, empty.history_rows) == (0, 0)
    assert (full.pads, full.history_rows) == (1, 500)
    assert full.bytes > empty.bytes > 0


# -- SQLite ----------------------------------------------------------------------------------

def test_journal_is_wal(tmp_path):
    with SqliteStore(tmp_path / "r.db") as st:
        assert st.journal_mode == "wal"


def test_a_version_1_sqlite_file_is_migrated_keeping_its_records(tmp_path):
    path = tmp_path / "old.db"
    con = sqlite3.connect(path)
    from registry.store import _SQLITE_SCHEMA_V1

    con.executescript(_SQLITE_SCHEMA_V1)
    con.execute("INSERT INTO meta VALUES ('schema_version', '1')")
    info = _info_at("a", 1000, 0)
    con.execute("INSERT INTO pads VALUES ('a', ?, NULL, 1, 1.0, 2.0)", (info.to_json(),))
    con.execute("INSERT INTO history (pad_id, stamp_s, state, ready, online) VALUES ('a', 1.5, 'READY', 1, 1)")
    con.commit()
    con.close()
    with SqliteStore(path) as st:
        assert st.get("a").info == info and len(st.history("a")) == 1
        st.update_status("a", _status("a", 1), 10.0, (EPOCH, 1))
        assert [r.pad_id for r in st.ready_near(*HOME, radius_m=2000.0, limit=5, status_after_s=0.0)] == ["a"]
    con = sqlite3.connect(path)
    assert con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()[0] == str(STORE_SCHEMA_VERSION)
    con.close()


def test_unopenable_path_is_a_storage_error(tmp_path):
    (tmp_path / "dir.db").mkdir()
    with pytest.raises(StorageError, match="cannot open"):
        SqliteStore(tmp_path / "dir.db")


def test_open_store_dsns(tmp_path, pg_dsn):
    # tmp_path is absolute, so this is sqlite:///ABS/PATH
    with open_store(dsn=f"sqlite://{tmp_path}/x.db") as st:
        assert isinstance(st, SqliteStore) and st.path == f"{tmp_path}/x.db"
    with open_store(db=tmp_path / "y.db") as st:
        assert st.path.endswith("y.db")
    with open_store(dsn=pg_dsn) as st:
        assert isinstance(st, PostgresStore)
    with pytest.raises(StorageError, match="unknown scheme"):
        open_store(dsn="mysql://x")
    with pytest.raises(StorageError, match="not both"):
        open_store(db="a.db", dsn="sqlite:///b.db")


# -- PostgreSQL ------------------------------------------------------------------------------

def test_unreachable_server_is_one_line_naming_host_port_db_without_the_password(postgres):
    dead_port = postgres.port + 1 if postgres.port < 65535 else postgres.port - 1
    with pytest.raises(StorageError) as ei:
        open_store(dsn=f"postgresql://u:secret@127.0.0.1:{dead_port}/fleet")
    msg = str(ei.value)
    assert msg.startswith(f"postgresql://u@127.0.0.1:{dead_port}/fleet: cannot connect: ")
    assert "\n" not in msg and "secret" not in msg
    with pytest.raises(StorageError, match=r"/nosuchdb: cannot connect: .*nosuchdb.* does not exist"):
        open_store(dsn=postgres.dsn("nosuchdb"))


def test_migrations_apply_once_even_when_replicas_start_together(pg_dsn):
    errors: list[BaseException] = []
    stores: list[PostgresStore] = []

    def start():
        try:
            stores.append(PostgresStore(pg_dsn))
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=start) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    try:
        assert errors == [] and len(stores) == 4
        with psycopg.connect(pg_dsn) as con:
            rows = con.execute("SELECT version, name FROM schema_version ORDER BY version").fetchall()
            assert rows == [(v, name) for v, name, _ in migrations()]
            # the lock is a transaction-level one: nobody holds it once the stores are open
            assert con.execute("SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' AND objid = %s",
                               (MIGRATION_LOCK & 0xFFFFFFFF,)).fetchone()[0] == 0
    finally:
        for st in stores:
            st.close()


def test_a_database_from_a_newer_registry_is_refused(pg_dsn):
    PostgresStore(pg_dsn).close()
    with psycopg.connect(pg_dsn, autocommit=True) as con:
        con.execute("INSERT INTO schema_version VALUES (99, '0099_future.sql', 0)")
    with pytest.raises(StorageError, match="schema version 99"):
        PostgresStore(pg_dsn)


def test_a_dropped_connection_is_reopened(pg_dsn):
    with PostgresStore(pg_dsn) as st:
        st.upsert_info(default_pad_info("a"), 1.0)
        with psycopg.connect(pg_dsn, autocommit=True) as con:
            con.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                        "WHERE application_name = 'tland-registry'")
        with pytest.raises(StorageError, match="read failed"):
            st.records()
        assert [r.pad_id for r in st.records()] == ["a"]


def test_statuses_before_the_info_start_the_history_when_the_info_comes(store_factory, tmp_path):
    """A pad's statuses can arrive before its geometry: the history must start with the state the
    pad was in when the registry learned it, not with the next change (a READY pad that faults at
    once would otherwise have a history of FAULT alone)."""
    from protocol.trust import Verified
    from registry.service import Registry, RegistryConfig
    from sim.testing.fleet import make_fleet

    def verified(st):  # what the registry's verifier hands on (its checks are tests/security's business)
        return Verified(st, None, EPOCH, st.seq, st.stamp_s, b"")

    with store_factory() as st:
        reg = Registry(RegistryConfig(), st, credentials=make_fleet(tmp_path / "fleet").credentials("registry", "registry"))
        reg._apply_status(verified(_status("a", 1)))            # no info yet: kept, not sampled
        reg._drain_writes()
        assert st.history("a", None, 10) == []
        reg._set_info(default_pad_info("a"))
        reg._apply_status(verified(_status("a", 2, PadState.FAULT)))
        reg._drain_writes()
        states = [s.state for s in st.history("a", None, 10)]
    assert states == [PadState.READY, PadState.FAULT]
