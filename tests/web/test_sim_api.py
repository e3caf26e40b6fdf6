"""pad_service/sim_api.py: the simulation-only fault-injection router, on its own."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from pad_service.sim_api import make_sim_router, sim_fault_names


@pytest.fixture
def app_and_calls():
    calls: list[tuple[int, list[str]]] = []
    logged: list[tuple[int, list[str]]] = []

    async def inject(channel: int, names: list[str]) -> None:
        calls.append((channel, names))

    channels = {0: 0, 1: 1, 2: 2, 3: 7}
    app = FastAPI()
    app.include_router(make_sim_router(inject, channel_of=channels.__getitem__, on_injected=lambda m, f: logged.append((m, f))))
    return app, calls, logged


def _post(app: FastAPI, body: dict):
    # TestClient runs the app on its own thread's loop (the browser fixture may own this one).
    with TestClient(app) as c:
        return c.post("/api/sim/inject-fault", json=body)


def test_injection_reaches_the_markers_firmware_channel(app_and_calls):
    app, calls, logged = app_and_calls
    r = _post(app, {"marker_id": 3, "faults": ["face_sensor_open", "fan_failure"]})
    assert r.status_code == 200 and r.json()["ok"] is True
    assert calls == [(7, ["face_sensor_open", "fan_failure"])]
    assert logged == [(3, ["face_sensor_open", "fan_failure"])]
    r = _post(app, {"marker_id": 3, "faults": []})
    assert r.status_code == 200 and calls[-1] == (7, [])


def test_unknown_fault_or_marker_is_refused_and_writes_nothing(app_and_calls):
    app, calls, _ = app_and_calls
    r = _post(app, {"marker_id": 1, "faults": ["gremlins"]})
    assert r.status_code == 422 and "gremlins" in r.text
    r = _post(app, {"marker_id": 9, "faults": ["peltier_open"]})
    assert r.status_code == 422 and "no marker 9" in r.text
    r = _post(app, {"marker_id": 1, "faults": [], "extra": 1})
    assert r.status_code == 422
    assert calls == []


def test_fault_names_come_from_the_register_map():
    names = sim_fault_names()
    assert "face_sensor_open" in names and "driver_stuck" in names
    assert len(names) == len(set(names))
