"""Fixtures of the registry tests: Zenoh on loopback only (multicast scouting off, explicit
tcp/127.0.0.1 endpoints on free ports), real processes through sim.testing.registry, and one
throw-away PostgreSQL server for the session (sim.testing.postgres) with a fresh database per
test that asks for one."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator

import pytest

from registry.service import Registry, RegistryConfig
from registry.simpad import SimPadFleet, fleet_infos
from registry.backends import open_store
from registry.store import RecordStore, SqliteStore
from registry.zenoh_config import ZenohSettings, open_session
from sim.testing.fleet import fleet_at
from sim.testing.postgres import PostgresServer, start_postgres
from sim.testing.registry import free_endpoint

HOME = (48.0803, 11.6380)


def wait_until(pred: Callable[[], object], timeout_s: float = 10.0, what: str = "condition") -> float:
    """Poll ``pred`` until truthy; returns the seconds it took, fails the test on timeout."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if pred():
            return time.monotonic() - t0
        time.sleep(0.01)
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture
def endpoint() -> str:
    return free_endpoint()


@pytest.fixture
def fleet(tmp_path):
    """The test's throw-away fleet (pads, the registry and vehicles all in it)."""
    return fleet_at(tmp_path / "fleet")


@pytest.fixture
def registry_factory(tmp_path, fleet) -> Iterator[Callable[..., Registry]]:
    """Registry in this process, listening on an endpoint; closes what it made."""
    made: list[tuple[Registry, SqliteStore]] = []

    def make(listen: str, db_name: str = "reg.db", **config: object) -> Registry:
        store = SqliteStore(tmp_path / db_name)
        reg = Registry(RegistryConfig(zenoh=ZenohSettings(listen=(listen,)), **config), store,  # type: ignore[arg-type]
                       credentials=fleet.credentials("registry", "registry")).start()
        made.append((reg, store))
        return reg

    yield make
    for reg, store in reversed(made):
        reg.close()
        store.close()


@pytest.fixture
def fleet_factory(fleet) -> Iterator[Callable[..., SimPadFleet]]:
    made: list[SimPadFleet] = []

    def make(connect: str, count: int = 5, seed: int = 1, prefix: str = "sim", period_s: float = 0.5,
             center: tuple[float, float] = HOME, spread_m: float = 20_000.0, mode: str = "peer") -> SimPadFleet:
        f = SimPadFleet(fleet_infos(count, center=center, spread_m=spread_m, seed=seed, prefix=prefix),
                        settings=ZenohSettings(mode=mode, connect=(connect,)), period_s=period_s,
                        signer_for=fleet.signer).start()
        made.append(f)
        return f

    yield make
    for f in reversed(made):
        f.close()


@pytest.fixture
def client_factory():
    made = []

    def make(connect: str):
        s = open_session(ZenohSettings(connect=(connect,)))
        made.append(s)
        return s

    yield make
    for s in reversed(made):
        s.close()


_db_numbers = itertools.count()


@pytest.fixture(scope="session")
def postgres() -> Iterator[PostgresServer]:
    """The session's PostgreSQL server (Debian's binaries; make test installs them when root)."""
    with start_postgres() as pg:
        yield pg


@pytest.fixture
def pg_dsn(postgres) -> str:
    """A fresh, empty database on the session's server."""
    return postgres.create_database(f"t{next(_db_numbers)}")


@pytest.fixture(params=["sqlite", "postgresql"])
def backend(request, tmp_path) -> str:
    """The DSN of an empty store, once per backend: SQLite in tmp_path, PostgreSQL a fresh database."""
    if request.param == "sqlite":
        return f"sqlite://{tmp_path}/r.db"
    return request.getfixturevalue("pg_dsn")


@pytest.fixture
def store_factory(backend) -> Iterator[Callable[[], RecordStore]]:
    """Opens the test's store (again: the same database); closes what it opened."""
    made: list[RecordStore] = []

    def make() -> RecordStore:
        st = open_store(dsn=backend)
        made.append(st)
        return st

    yield make
    for st in made:
        st.close()
