"""Lightweight simulated pads: many pads in one process, one Zenoh session.

Each simulated pad speaks the pad contract exactly as far as the registry and vehicles see it
(keys from :mod:`protocol.keys`, payloads from :mod:`protocol.messages`):

    liveliness token  tland/pad/{id}/alive
    queryable         tland/pad/{id}/info     -> PadInfo (the paper pad at the pad's site)
    queryable         tland/pad/{id}/status   -> latest PadStatus
    publisher         tland/pad/{id}/status   every ``period_s`` (default 1 s), the pads'
                                               phases spread evenly over the period

Each pad signs its info and status with its own key (``signer_for(pad_id)`` gives its
:class:`protocol.trust.Signer`; tests and ``tland registry simpads --fleet DIR`` use a
:class:`protocol.trust.Fleet`). There is no thermal model: a pad's state is what the test or benchmark sets
(:meth:`SimPadFleet.set_state`, :meth:`SimPadFleet.reserve`); :meth:`SimPadFleet.kill` drops a
pad's token and entities as a crashed pad would. Used by the registry's tests, the 200-pad load
benchmark and ``tland registry simpads``.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import zenoh

from protocol import keys
from protocol.messages import (
    Intent,
    MarkerStatus,
    PadInfo,
    PadState,
    PadStatus,
    SessionSummary,
    default_pad_info,
)
from protocol.trust import Signer
from registry.geo import offset_deg
from registry.zenoh_config import ZenohSettings, open_session

DEFAULT_PERIOD_S = 1.0
BACKGROUND_TEMP_C = 12.0


def fleet_infos(
    count: int,
    *,
    center: tuple[float, float] = (48.0803, 11.6380),
    spread_m: float = 20_000.0,
    seed: int = 0,
    prefix: str = "sim",
) -> list[PadInfo]:
    """``count`` paper pads named ``{prefix}-000``... scattered uniformly in a disc of radius
    ``spread_m`` around ``center`` (seeded)."""
    rng = random.Random(seed)
    out = []
    for i in range(count):
        r = spread_m * rng.random() ** 0.5
        a = rng.uniform(0.0, 2.0 * math.pi)
        lat, lon = offset_deg(center[0], center[1], r * math.cos(a), r * math.sin(a))
        out.append(default_pad_info(pad_id=f"{prefix}-{i:03d}", name=f"{prefix} pad {i}", lat_deg=lat, lon_deg=lon))
    return out


@dataclass
class _SimPad:
    info: PadInfo
    state: PadState = PadState.READY
    seq: int = 0
    session: SessionSummary | None = None
    alive: bool = False
    entities: list[object] = field(default_factory=list)
    publisher: zenoh.Publisher | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)


def _status(p: _SimPad, stamp_s: float) -> PadStatus:
    ready = p.state is PadState.READY
    markers = []
    for m in p.info.markers:
        contrast = p.info.contrast_target_k if p.state in (PadState.READY, PadState.DEGRADED) else 2.0
        markers.append(MarkerStatus(
            marker_id=m.marker_id, enabled=p.state is not PadState.OFF, polarity=m.polarity,
            face_temp_c=BACKGROUND_TEMP_C + contrast, sink_temp_c=BACKGROUND_TEMP_C + 1.0,
            contrast_k=contrast, target_contrast_k=p.info.contrast_target_k,
            duty_permille=300, power_w=1.5, at_contrast=ready,
        ))
    p.seq += 1
    return PadStatus(
        pad_id=p.info.pad_id, seq=p.seq, stamp_s=stamp_s, state=p.state, ready=ready,
        markers=markers, total_power_w=6.0 if p.state is not PadState.OFF else 0.0,
        background_temp_c=BACKGROUND_TEMP_C,
        reasons=[] if ready else [f"simulated pad in state {p.state.value}"],
        faults=["simulated fault"] if p.state is PadState.FAULT else [],
        session=p.session,
    )


class SimPadFleet:
    """N simulated pads on one Zenoh session (opened from ``settings``, or given)."""

    def __init__(
        self,
        infos: Sequence[PadInfo],
        *,
        settings: ZenohSettings | None = None,
        session: zenoh.Session | None = None,
        period_s: float = DEFAULT_PERIOD_S,
        wall: Callable[[], float] = time.time,
        signer_for: Callable[[str], Signer],
    ):
        if settings is None and session is None:
            raise ValueError("SimPadFleet needs settings or a session")
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        ids = [i.pad_id for i in infos]
        if len(set(ids)) != len(ids):
            raise ValueError("simulated pad ids must be unique")
        self._settings = settings
        self._session = session
        self._own = session is None
        self.period_s = period_s
        self._wall = wall
        self._pads = {i.pad_id: _SimPad(info=i) for i in infos}
        self._signers = {i.pad_id: signer_for(i.pad_id) for i in infos}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._queryables: list[object] = []
        self._order_rng = random.Random(len(ids))
        self.published = 0

    @property
    def pad_ids(self) -> list[str]:
        return list(self._pads)

    def info(self, pad_id: str) -> PadInfo:
        return self._pads[pad_id].info

    @property
    def session(self) -> zenoh.Session:
        assert self._session is not None, "fleet not started"
        return self._session

    def start(self) -> SimPadFleet:
        if self._session is None:
            assert self._settings is not None
            self._session = open_session(self._settings)
        for pad_id in self._pads:
            self.revive(pad_id)
        # two queryables for the whole fleet, not two per pad: each Python callback costs its own
        # thread, and 2,000 pads' 4,000 threads had held the machine at a load of 600-1,100
        s = self.session
        self._queryables = [
            s.declare_queryable(keys.ALL_PADS_INFO, lambda q: self._answer(q, "info")),
            s.declare_queryable(keys.ALL_PADS_STATUS, lambda q: self._answer(q, "status")),
        ]
        self._thread = threading.Thread(target=self._run, name="simpads", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for q in self._queryables:
            try:
                q.undeclare()  # type: ignore[attr-defined]
            except zenoh.ZError:
                pass
        self._queryables = []
        for pad_id in self._pads:
            self.kill(pad_id)
        if self._own and self._session is not None:
            self._session.close()
        self._session = None

    def __enter__(self) -> SimPadFleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- control ----------------------------------------------------------------------------

    def set_state(self, pad_id: str, state: PadState, publish: bool = True) -> None:
        p = self._pads[pad_id]
        with p.lock:
            p.state = state
        if publish:
            self.publish(pad_id)

    def reserve(self, pad_id: str, vehicle_id: str | None, publish: bool = True) -> None:
        """Show the pad as held by ``vehicle_id`` (None: free) in its status."""
        p = self._pads[pad_id]
        with p.lock:
            p.session = None if vehicle_id is None else SessionSummary(
                session_id=f"s-{pad_id}", vehicle_id=vehicle_id, intent=Intent.LANDING,
                expires_s=self._wall() + 60.0)
        if publish:
            self.publish(pad_id)

    def kill(self, pad_id: str) -> None:
        """Drop the pad's token and publisher, and stop answering for it (what the network sees
        of a crash)."""
        p = self._pads[pad_id]
        with p.lock:
            ents, p.entities, p.publisher, p.alive = p.entities, [], None, False
        for ent in reversed(ents):
            try:
                ent.undeclare()  # type: ignore[attr-defined]
            except zenoh.ZError:
                pass

    def revive(self, pad_id: str) -> None:
        p = self._pads[pad_id]
        if p.alive:
            return
        s = self.session
        pub = s.declare_publisher(keys.pad_status(pad_id))
        ents: list[object] = [pub, s.liveliness().declare_token(keys.pad_alive(pad_id))]
        with p.lock:
            p.entities, p.publisher, p.alive = ents, pub, True

    def _answer(self, q: zenoh.Query, what: str) -> None:
        """A query on pads' info or status: each live pad whose key it names answers."""
        key_of = keys.pad_info if what == "info" else keys.pad_status
        asked = str(q.key_expr)
        parts = asked.split("/")
        if "*" not in asked and len(parts) == 4 and parts[2] in self._pads:
            ids = [parts[2]]  # one pad named: no scan of the fleet
        else:
            ids = [i for i in self._pads if zenoh.KeyExpr(key_of(i)).intersects(q.key_expr)]
            # in a new order each time, as separate pads' answers arrive: answered one after the
            # other from one process, a fleet-wide query cut off by its timeout would otherwise
            # always get the same first few hundred
            self._order_rng.shuffle(ids)
        for pad_id in ids:
            p = self._pads[pad_id]
            with p.lock:
                if not p.alive:
                    continue
                msg = p.info if what == "info" else _status(p, self._wall())
            q.reply(key_of(pad_id), self._signers[pad_id].sign_message(msg, key_of(pad_id)))

    def publish(self, pad_id: str) -> None:
        p = self._pads[pad_id]
        with p.lock:
            if not p.alive or p.publisher is None:
                return
            payload = self._signers[pad_id].sign_message(_status(p, self._wall()), keys.pad_status(pad_id))
            pub = p.publisher
        try:
            pub.put(payload)
            self.published += 1
        except zenoh.ZError:
            pass  # killed meanwhile

    def _run(self) -> None:
        ids = list(self._pads)
        if not ids:
            return
        slot_s = self.period_s / len(ids)
        t_next = time.monotonic()
        while not self._stop.is_set():
            for pad_id in ids:
                if self._stop.is_set():
                    return
                self.publish(pad_id)
                t_next += slot_s
                delay = t_next - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                elif delay < -self.period_s:  # fell behind by a whole period: do not burst
                    t_next = time.monotonic()
