"""The pad's Zenoh node (eclipse-zenoh 1.x). Every key comes from :mod:`protocol.keys`.

    tland/pad/{pad_id}/info                 queryable  -> PadInfo (current polarity, firmware version)
    tland/pad/{pad_id}/status               publisher (>= 2 Hz and on change) + queryable (latest)
    tland/pad/{pad_id}/session              queryable  SessionRequest -> SessionReply, or reply_err(ErrorReply)
    tland/pad/{pad_id}/session/*/phase      subscriber PhaseHint (from the session holder)
    tland/pad/{pad_id}/session/*/release    subscriber SessionRelease
    tland/pad/{pad_id}/alive                liveliness token
    tland/vehicle/{vehicle_id}/state        subscriber VehicleState, of the session holder only (the
                                            subscription follows the holder in the published status)
    tland/sim/pad/{pad_id}/plant            publisher PlantState (``--sim`` only)

Every payload the node sends (info, status, session replies and the ErrorReply of a
``reply_err``) is a signed envelope of the pad's own key (:mod:`protocol.trust`); everything a
vehicle sends (session requests, phase hints, releases) must be signed by that vehicle's key and
verify against the fleet trust store, and renewals, releases, hints and vehicle states only count
from the key that holds the session. Replies always use the concrete key (never the query's wildcard). A query
that is malformed or does not verify gets ``reply_err`` and changes nothing; unverifiable puts are
dropped. Both are counted per cause (``/api/health`` "trust") and logged, and become at most one
event per cause per minute.

Security. Zenoh's own TLS with mutual authentication and its access control are configured in a
zenoh JSON5 file given as ``[zenoh] config_file`` (``--zenoh-config FILE``); the mode and the
endpoints from pad.toml / the command line are applied on top. Example
(``pad_service/examples/zenoh-mtls.json5``)::

    {
      listen: { endpoints: ["tls/127.0.0.1:7447"] },
      transport: { link: { tls: {
          root_ca_certificate: "ca.pem",            // the fleet CA: clients must present a cert it signed
          listen_private_key: "pad-key.pem",
          listen_certificate: "pad-cert.pem",
          enable_mtls: true,
      } } },
      access_control: { ... },                    // role-scoped, by certificate common name: see the file
    }

A client without a certificate signed by that CA cannot open a session to the pad at all, so
its queries get no replies (tests/pad_service/test_zenoh_tls.py).

With a fleet router instead, the pad is a client (``--zenoh-mode client``) and the router
enforces the access control for every role: ``protocol/zenoh_examples/`` (``router.json5``,
``pad-01.json5``; the rules are built by ``protocol/zenoh_acl.py``).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import zenoh

from pad_service.errors import ConfigError, SessionRefused
from pad_service.service import PadService
from protocol import keys
from protocol.messages import ErrorReply, PadStatus, PhaseHint, PlantState, SessionAction, SessionRelease, SessionReply
from protocol.zenoh_config import ZenohConfigError, ZenohSettings

log = logging.getLogger("tland.pad.zenoh")


def zenoh_config(*, mode: str = "peer", listen: Sequence[str] = (), connect: Sequence[str] = (),
                 config_file: Path | None = None, multicast: bool = False) -> zenoh.Config:
    """A zenoh config: the optional file first, then mode, endpoints and scouting on top
    (:mod:`protocol.zenoh_config`, shared with the vehicle and the registry)."""
    try:
        return ZenohSettings(mode=mode, listen=tuple(listen), connect=tuple(connect), config_file=config_file,
                             multicast_scouting=multicast, where="zenoh").to_config(zenoh.Config)
    except ZenohConfigError as exc:
        raise ConfigError("zenoh", "", str(exc)) from exc


def _payload(query: zenoh.Query) -> bytes | None:
    p = query.payload
    return None if p is None else p.to_bytes()


class PadNode:
    def __init__(self, service: PadService, *, zcfg: zenoh.Config):
        self.service = service
        self.pad_id = service.pad_id
        self._zcfg = zcfg
        self.session: zenoh.Session | None = None
        self._decls: list[object] = []
        self._status_pub = None
        self._plant_pub = None
        self._signer = service.credentials.signer
        self._status_signed: tuple[PadStatus, bytes] | None = None
        self._vehicle_sub = None
        self._vehicle_followed: str | None = None

    def _err(self, query: zenoh.Query, key_expr: str, error: str, details: list[str] | None = None) -> None:
        try:
            query.reply_err(self._signer.sign_message(ErrorReply(error=error, details=details or []), key_expr))
        except Exception:
            log.exception("reply_err failed")

    def _signed_status(self, status: PadStatus) -> bytes:
        cached = self._status_signed
        if cached is not None and cached[0] is status:
            return cached[1]
        raw = self._signer.sign_message(status, keys.pad_status(self.pad_id))
        self._status_signed = (status, raw)
        return raw

    def open(self) -> None:
        try:
            self.session = zenoh.open(self._zcfg)
        except Exception as exc:
            raise ConfigError("zenoh", "", f"cannot open the zenoh session: {exc}") from exc
        s = self.session
        pid = self.pad_id
        self._decls.append(s.declare_queryable(keys.pad_info(pid), self._on_info))
        self._decls.append(s.declare_queryable(keys.pad_status(pid), self._on_status_query))
        self._decls.append(s.declare_queryable(keys.pad_session(pid), self._on_session))
        self._decls.append(s.declare_subscriber(keys.pad_session_all(pid), self._on_session_put))
        self._status_pub = s.declare_publisher(keys.pad_status(pid))
        self._plant_pub = s.declare_publisher(keys.sim_pad_plant(pid)) if self.service.sim else None
        self._decls.append(s.liveliness().declare_token(keys.pad_alive(pid)))
        self.service.status_listeners.append(self.publish_status)
        if self._plant_pub is not None:
            self.service.plant_listeners.append(self.publish_plant)

    def close(self) -> None:
        self._follow_vehicle(None)
        if self.publish_status in self.service.status_listeners:
            self.service.status_listeners.remove(self.publish_status)
        if self.publish_plant in self.service.plant_listeners:
            self.service.plant_listeners.remove(self.publish_plant)
        for d in reversed(self._decls):
            try:
                d.undeclare()  # type: ignore[attr-defined]
            except Exception:
                pass
        self._decls.clear()
        if self.session is not None:
            try:
                self.session.close()
            except Exception:
                pass
            self.session = None

    # ---- publishers ---------------------------------------------------------------------------
    def publish_status(self, status: PadStatus) -> None:
        if self._status_pub is not None:
            self._status_pub.put(self._signed_status(status))
            self._follow_vehicle(status.session.vehicle_id if status.session else None)

    def _follow_vehicle(self, vehicle_id: str | None) -> None:
        """Subscribe to the state of the vehicle that holds the session (and to nobody else's:
        other vehicles' states are not this pad's business)."""
        if vehicle_id == self._vehicle_followed:
            return
        if self._vehicle_sub is not None:
            try:
                self._vehicle_sub.undeclare()
            except Exception:
                log.debug("vehicle state subscriber: undeclare failed", exc_info=True)
            self._vehicle_sub = None
        self._vehicle_followed = vehicle_id
        if vehicle_id is not None and self.session is not None:
            try:
                self._vehicle_sub = self.session.declare_subscriber(keys.vehicle_state(vehicle_id), self._on_vehicle_state)
            except Exception:
                log.exception("cannot subscribe to the state of vehicle %s", vehicle_id)
                self._vehicle_followed = None  # try again with the next status

    def publish_plant(self, plant: PlantState) -> None:
        if self._plant_pub is not None:
            self._plant_pub.put(plant.to_bytes())

    # ---- queryables (zenoh threads) -------------------------------------------------------------
    def _on_info(self, query: zenoh.Query) -> None:
        try:
            k = keys.pad_info(self.pad_id)
            if _payload(query):
                self._err(query, k, "the info query takes no payload")
                return
            query.reply(k, self._signer.sign_message(self.service.current_info(), k))
        except Exception as exc:
            log.exception("info query failed")
            self._err(query, keys.pad_info(self.pad_id), f"internal error: {type(exc).__name__}")

    def _on_status_query(self, query: zenoh.Query) -> None:
        try:
            if _payload(query):
                self._err(query, keys.pad_status(self.pad_id), "the status query takes no payload")
                return
            query.reply(keys.pad_status(self.pad_id), self._signed_status(self.service.latest_status()))
        except Exception as exc:
            log.exception("status query failed")
            self._err(query, keys.pad_status(self.pad_id), f"internal error: {type(exc).__name__}")

    def _on_session(self, query: zenoh.Query) -> None:
        k = keys.pad_session(self.pad_id)
        try:
            v = self.service.sessions.verify_request(_payload(query))  # authenticity first, standby or not
            if self.service.controls.standby and v.message.action is SessionAction.RESERVE:
                req = v.message
                reply = SessionReply(pad_id=self.pad_id, vehicle_id=req.vehicle_id, nonce=req.nonce, action=req.action,
                                     granted=False, reason="pad is in standby (operator)")
            else:
                reply = self.service.sessions.handle(v)
            query.reply(k, self._signer.sign_message(reply, k))
        except SessionRefused as exc:
            self._err(query, k, str(exc))
        except Exception as exc:
            log.exception("session query failed")
            self._err(query, k, f"internal error: {type(exc).__name__}")

    def _on_vehicle_state(self, sample: zenoh.Sample) -> None:
        try:
            v = self.service.sessions.verify_vehicle_state(sample.payload.to_bytes(), str(sample.key_expr))
            if v is not None:
                self.service.vehicle_state(v)
        except Exception:
            log.exception("vehicle state on %s failed", sample.key_expr)

    def _on_session_put(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        raw = sample.payload.to_bytes()
        sessions = self.service.sessions
        try:
            if key.endswith("/phase"):
                hint = sessions.verify_put(raw, PhaseHint, key)
                if hint is not None:
                    self.service.phase_hint(hint)
            elif key.endswith("/release"):
                rel = sessions.verify_put(raw, SessionRelease, key)
                if rel is not None:
                    sessions.release_put(rel)
            else:
                sessions.verifier.refusals.add("unknown-key", key)
        except Exception:
            log.exception("session put on %s failed", key)
