"""A tiny stand-in for the pad service's HTTP API, for developing the dashboard only.

The committed browser tests run against the real ``tland pad --sim`` with padfw-sim; this fake
exists so the page can be worked on without it (``python tests/web/fake_pad.py --port 8099``).
It models four markers warming towards their contrast target under a 10 W cap.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import threading
import time
from pathlib import Path

import uvicorn
from fastapi import FastAPI, Header, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.staticfiles import StaticFiles

from protocol.messages import default_pad_info

WEB = Path(__file__).resolve().parents[2] / "web"


def make_app(token: str, time_scale: float) -> FastAPI:
    info = default_pad_info()
    holder: dict[str, asyncio.AbstractEventLoop] = {}

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI):
        holder["loop"] = asyncio.get_running_loop()
        threading.Thread(target=step, daemon=True).start()
        yield

    app = FastAPI(lifespan=lifespan)
    lock = threading.Lock()
    bg = 12.0
    sim = {
        "heating": True, "standby": False, "target": info.contrast_target_k, "faults": [],
        "face": {m.marker_id: bg for m in info.markers}, "seq": 0, "events": [], "telemetry": [],
        "session": None, "sessions": [],
    }

    def event(kind: str, severity: str, message: str, **data: object) -> dict:
        ev = {"id": len(sim["events"]) + 1, "stamp_s": time.time(), "kind": kind, "severity": severity,
              "message": message, "data": data}
        sim["events"].append(ev)
        return ev

    def status() -> dict:
        on = sim["heating"] and not sim["standby"] and not sim["faults"]
        markers, total = [], 0.0
        for m in info.markers:
            face = sim["face"][m.marker_id]
            contrast = face - bg
            err = sim["target"] - contrast
            want = (max(0.0, min(1.0, err / 2.0)) * 0.8 + 0.2 * max(0.0, min(1.0, contrast / sim["target"]))) if on else 0.0
            power = want * (4.0 if m.marker_id == 0 else 2.0)
            markers.append({"marker_id": m.marker_id, "enabled": on, "polarity": "hot", "face_temp_c": face,
                            "sink_temp_c": bg + 1.0 + power, "contrast_k": contrast,
                            "target_contrast_k": sim["target"], "duty_permille": int(want * 1000),
                            "power_w": power, "at_contrast": abs(err) < 0.5,
                            "faults": list(sim["faults"]) if m.marker_id == 1 else []})
            total += power
        scale = min(1.0, 10.0 / total) if total > 0 else 1.0
        for ms in markers:
            ms["power_w"] *= scale
        total *= scale
        reasons: list[str] = []
        if sim["faults"]:
            state = "FAULT"
            reasons.append("a firmware fault is latched: " + ", ".join(sim["faults"]))
        elif not on:
            state = "OFF"
            reasons.append("heating is off (operator)" if not sim["heating"] else "standby")
        elif all(ms["at_contrast"] for ms in markers):
            state = "READY"
        else:
            state = "WARMING"
            for ms in markers:
                if not ms["at_contrast"]:
                    reasons.append(f"marker {ms['marker_id']} at {ms['contrast_k']:.1f} K of {sim['target']:.1f} K")
        sim["seq"] += 1
        return {"schema_version": 1, "pad_id": info.pad_id, "seq": sim["seq"], "stamp_s": time.time(),
                "state": state, "ready": state == "READY", "markers": markers, "total_power_w": total,
                "budget_w": 10.0, "supply_power_w": total * 1.03 + 0.4, "background_temp_c": bg,
                "reasons": reasons, "time_to_ready_s": 30.0 / time_scale if state == "WARMING" else None,
                "faults": list(sim["faults"]), "session": sim["session"], "firmware_version": "fake-1"}

    subscribers: list[asyncio.Queue] = []

    def step() -> None:
        last_state = None
        while True:
            with lock:
                st = status()
                on = sim["heating"] and not sim["standby"] and not sim["faults"]
                for ms in st["markers"]:
                    mid = ms["marker_id"]
                    goal = bg + sim["target"] if on else bg
                    sim["face"][mid] += (goal - sim["face"][mid]) * min(1.0, 0.01 * time_scale)
                sim["telemetry"].append({"stamp_s": st["stamp_s"], "total_power_w": st["total_power_w"],
                                         "supply_power_w": st["supply_power_w"], "background_temp_c": bg,
                                         "markers": [{k: ms[k] for k in ("marker_id", "face_temp_c", "sink_temp_c",
                                                                         "contrast_k", "duty_permille", "power_w")}
                                                     for ms in st["markers"]]})
                msgs = [{"type": "status", "status": st}]
                if st["state"] != last_state:
                    msgs.append({"type": "event", **event("state", "info", f"state {last_state} -> {st['state']}")})
                    last_state = st["state"]
            for q in list(subscribers):
                for msg in msgs:
                    holder["loop"].call_soon_threadsafe(q.put_nowait, msg)
            time.sleep(0.5)

    def auth(authorization: str | None) -> None:
        if not authorization or not authorization.startswith("Bearer "):
            raise HTTPException(401, "operator token required")
        if authorization[7:] != token:
            raise HTTPException(403, "wrong operator token")


    @app.get("/api/info")
    def get_info() -> dict:
        return info.model_dump(mode="json")

    @app.get("/api/status")
    def get_status() -> dict:
        with lock:
            return status()

    @app.get("/api/events")
    def get_events(since: int = 0, kind: str | None = None, limit: int = 200) -> list:
        evs = [e for e in sim["events"] if e["id"] > since and (kind is None or e["kind"] == kind)]
        return evs[-limit:]

    @app.get("/api/telemetry")
    def get_telemetry(since: float = 0.0) -> list:
        return [r for r in sim["telemetry"] if r["stamp_s"] > since][::4]

    @app.get("/api/session")
    def get_session() -> dict:
        return {"current": sim["session"], "recent": sim["sessions"]}

    @app.get("/api/health")
    def get_health() -> dict:
        return {"link": {"connected": True, "polls": 0, "missed_polls": 0, "crc_errors": 0, "timeouts": 0,
                         "retries": 0, "reconnects": 0}}

    @app.get("/api/auth/check")
    def check(authorization: str | None = Header(None)) -> dict:
        auth(authorization)
        return {"ok": True, "message": "token accepted"}

    @app.post("/api/control/{what}")
    async def control(what: str, request: Request, authorization: str | None = Header(None)) -> dict:
        auth(authorization)
        body = await request.json()
        with lock:
            if what == "heating":
                sim["heating"] = bool(body["on"])
            elif what == "standby":
                sim["standby"] = bool(body["on"])
            elif what == "contrast":
                sim["target"] = float(body["contrast_k"])
            elif what == "clear-faults":
                sim["faults"] = []
            else:
                raise HTTPException(404, "unknown control")
            event("operator", "info", f"operator: {what} {body}")
        return {"ok": True, "message": f"{what} applied"}

    @app.post("/api/sim/inject-fault")
    async def inject(request: Request) -> dict:
        body = await request.json()
        with lock:
            sim["faults"] = ["thermistor_open"]
            event("fault", "error", f"fault latched: thermistor_open on marker {body.get('marker_id', 1)}")
        return {"ok": True, "message": "injected"}

    @app.post("/api/sim/session")
    async def fake_session() -> dict:
        with lock:
            sim["session"] = {"session_id": "s-1", "vehicle_id": "uav-7", "intent": "landing",
                              "expires_s": time.time() + 60, "phase": "approach", "height_m": 8.5}
            sim["sessions"].append(sim["session"])
        return {"ok": True}

    @app.websocket("/api/live")
    async def live(ws: WebSocket) -> None:
        await ws.accept()
        q: asyncio.Queue = asyncio.Queue()
        subscribers.append(q)
        try:
            while True:
                await ws.send_json(await q.get())
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            subscribers.remove(q)

    app.mount("/", StaticFiles(directory=WEB, html=True), name="web")
    return app


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--port", type=int, default=8099)
    p.add_argument("--token", default="secret")
    p.add_argument("--time-scale", type=float, default=5.0)
    a = p.parse_args()
    uvicorn.run(make_app(a.token, a.time_scale), host="127.0.0.1", port=a.port, log_level="warning")


if __name__ == "__main__":
    main()
