"""The registry: discovers pads over Zenoh, keeps their records, answers queries.

Discovery (all keys from :mod:`protocol.keys`)::

    liveliness subscriber tland/pad/*/alive (history=True)
        PUT    -> pad online; fetch tland/pad/{id}/info (PadInfo) and the latest status
        DELETE -> pad offline at once (Zenoh drops a token when its session closes or its
                  link dies: a killed process is seen within milliseconds, a silent one
                  within the pad's announced transport lease)
    subscriber tland/pad/*/status  -> last status, last_seen, status history

    queryable tland/registry/pads        ?near=LAT,LON;radius_m=R;ready=true;online=true;limit=N
                                          -> RegistryAnswer, or reply_err(ErrorReply)
    queryable tland/registry/pad/{id}    ?since=UNIX_S;limit=N -> RegistryPadHistory
                                          (a wildcard id: one reply per known pad)

Trust (protocol.trust, pad_service/README.md "Trust"): a pad's info and status count only when
they verify as signed by that pad's own key in the fleet trust store, for their key, fresh by
the pad's (boot epoch, seq); everything else is dropped and counted (``stats.refused``, logged
once per cause per minute). So a fake pad is never admitted, a spoofed FAULT (or READY) never
reaches the table or the store, and a replayed old status cannot pin a pad. Answers are signed
by the registry's key and carry each pad's own signed info and status (``info_signed``,
``status_signed``), so a vehicle verifies the pad itself and trusts the registry only for the
ranking.

Discovery under abuse: info is fetched by *sweeps*, one wildcard ``get`` of
``tland/pad/*/info`` whose verified replies are taken as they stream in, never one get per
token. One sweep slot serves new tokens (an honest pad's reply arrives in milliseconds whatever
else is on the network), one serves retries; an id that did not answer backs off (doubling from
``info_retry_s`` up to ``MAX_BACKOFF_S``), and an id whose token goes away without ever having
sent verified info is forgotten. So 10,000 bogus tokens and a silent queryable cost a sweep a
minute, not a core.

Zenoh delivers samples on its own threads; they only touch the in-memory table (under a lock)
and queue store writes. One writer thread applies those writes in batches (one transaction per
burst), two sweep threads fetch pad info (a blocking ``get`` must not run on a Zenoh callback
thread), and a maintenance tick starts retry sweeps and writes periodic history.

History: a sample is written when a pad's state, ready flag or online flag changes, and for
the first status in each ``history_interval_s`` slot of the pad's own clock while nothing
changes (an online pad that publishes nothing: every ``SILENT_SAMPLE_INTERVALS`` intervals).
Each sample carries the (epoch, seq) of its status, so replicas sharing one database write it
once. Samples older than ``history_keep_s`` (default 30 days) are deleted every ten minutes
in batches (``RecordStore.prune_history``).

Clocks: ``wall`` (Unix seconds) stamps first/last seen and history, since those cross process
boundaries; ``monotonic`` measures status age for readiness.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import zenoh

import base64

from protocol import keys
from protocol.errors import InvalidIdError, MessageValidationError
from protocol.trust import Credentials, Role, TrustError, Verified, Verifier
from protocol.messages import (
    REGISTRY_DEFAULT_LIMIT,
    ErrorReply,
    PadInfo,
    PadState,
    PadStatus,
    RegistryAnswer,
    RegistryPadHistory,
    RegistryPadRecord,
    RegistryQuery,
    StatusSample,
    parse,
)
from registry.errors import RegistryConfigError, RegistryLinkError, StorageConflict
from registry.select import DEFAULT_MAX_STATUS_AGE_S, Candidate, is_ready, select_pads
from registry.store import DEFAULT_HISTORY_LIMIT, RecordStore, StatusVersion
from registry.zenoh_config import ZenohSettings, open_session

log = logging.getLogger("tland.registry")

DEFAULT_HISTORY_INTERVAL_S = 10.0
DEFAULT_INFO_TIMEOUT_S = 2.0
DEFAULT_INFO_RETRY_S = 1.0
DEFAULT_TICK_S = 0.25
DEFAULT_HISTORY_KEEP_S = 30 * 86400.0
PRUNE_EVERY_S = 600.0
SILENT_SAMPLE_INTERVALS = 2
MAX_BACKOFF_S = 60.0
NEW_SWEEP_TIMEOUT_S = 0.5
"""An id that never answers with verified info is asked at most this rarely."""
MAX_HISTORY_LIMIT = 10_000
WILDCARD_STATUS_FROM = 8
"""A sweep that found more new pads than this fetches their statuses with one wildcard get."""
CONFLICT_RETRIES = 5
"""A batch that lost a deadlock with another replica's runs again up to this many times."""


@dataclass(frozen=True, kw_only=True)
class RegistryConfig:
    zenoh: ZenohSettings = field(default_factory=ZenohSettings)
    max_status_age_s: float = DEFAULT_MAX_STATUS_AGE_S
    """A READY status older than this (registry clock) no longer counts as ready."""
    history_interval_s: float = DEFAULT_HISTORY_INTERVAL_S
    """Write a history sample at least this often per online pad, even without a change."""
    info_timeout_s: float = DEFAULT_INFO_TIMEOUT_S
    info_retry_s: float = DEFAULT_INFO_RETRY_S
    history_keep_s: float = DEFAULT_HISTORY_KEEP_S
    """History older than this is deleted (checked every ``PRUNE_EVERY_S``)."""
    dashboard_url_template: str | None = None
    """Fallback link for pads whose info has no dashboard_url, with ``{pad_id}``."""

    def __post_init__(self) -> None:
        for name in ("max_status_age_s", "history_interval_s", "info_timeout_s", "info_retry_s", "history_keep_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and v < 1e9):
                raise RegistryConfigError(f"registry config: {name} must be a positive number of seconds, got {v!r}")
        t = self.dashboard_url_template
        if t is not None and (not t.startswith(("http://", "https://")) or "{pad_id}" not in t):
            raise RegistryConfigError(
                f"registry config: dashboard_url_template must be an http(s) URL containing {{pad_id}}, got {t!r}"
            )


@dataclass
class _Entry:
    pad_id: str
    online: bool = False
    info: PadInfo | None = None
    status: PadStatus | None = None
    status_rx_mono: float | None = None
    first_seen_s: float | None = None
    last_seen_s: float = 0.0
    info_wanted: bool = False
    info_next_try_mono: float = 0.0
    info_backoff_s: float = 0.0
    info_raw: bytes | None = None
    status_ver: Verified[PadStatus] | None = None
    last_sample: tuple[PadState, bool, bool] | None = None
    last_sample_mono: float = float("-inf")
    last_sample_bucket: int | None = None
    """history_interval_s slot of the pad's own clock its last sampled status fell in."""
    last_sample_version: StatusVersion | None = None
    _record: RegistryPadRecord | None = None  # cached view, made when asked for after a change
    _stale: bool = True

    def changed(self) -> None:
        """Called under the registry's lock on every change: the view is made again when next
        asked for (a pad's 1 Hz statuses would otherwise base64 each into a record no query read)."""
        self._stale = True

    @property
    def record(self) -> RegistryPadRecord | None:
        if self._stale:
            self._record = self._make_record()
            self._stale = False
        return self._record

    def _make_record(self) -> RegistryPadRecord | None:
        if self.info is None or self.first_seen_s is None:
            return None
        return RegistryPadRecord.model_construct(
            pad_id=self.pad_id, info=self.info, last_status=self.status, online=self.online,
            first_seen_s=self.first_seen_s, last_seen_s=self.last_seen_s, distance_m=None,
            info_signed=None if self.info_raw is None else base64.b64encode(self.info_raw).decode(),
            status_signed=None if self.status_ver is None else base64.b64encode(self.status_ver.raw).decode(),
        )


@dataclass
class RegistryStats:
    pads: int = 0
    online: int = 0
    ready: int = 0
    status_received: int = 0
    status_rejected: int = 0
    info_fetched: int = 0
    info_failed: int = 0
    queries: int = 0
    bad_queries: int = 0
    write_queue: int = 0
    history_pruned: int = 0
    store_conflicts: int = 0
    """Batches run again after losing a deadlock with another replica's (PostgreSQL)."""
    sweeps: int = 0
    unknown_ids: int = 0
    """Ids with a token but no verified info yet (bogus tokens land here and back off)."""
    refused: dict[str, int] = field(default_factory=dict)
    """Unverifiable info/status per cause (protocol.trust)."""


def _version(v: Verified[PadStatus] | None) -> StatusVersion | None:
    return None if v is None else (v.epoch, v.seq)


def error_reply(exc: MessageValidationError | InvalidIdError | str, error: str = "bad registry query") -> ErrorReply:
    if isinstance(exc, MessageValidationError):
        return ErrorReply(error=error, details=[f"{p or '<root>'}: {r}" for p, r in exc.errors])
    return ErrorReply(error=error, details=[str(exc)])


class Registry:
    """The fleet landing-site registry. ``start()`` it (or use it as a context manager)."""

    def __init__(
        self,
        config: RegistryConfig,
        store: RecordStore,
        *,
        session: zenoh.Session | None = None,
        credentials: Credentials,
        wall: Callable[[], float] = time.time,
        monotonic: Callable[[], float] = time.monotonic,
    ):
        if credentials.identity.role is not Role.REGISTRY:
            raise RegistryConfigError(f"the registry signs with a registry key, got {credentials.identity}")
        self.config = config
        self.credentials = credentials
        self._signer = credentials.signer
        self.verifier = Verifier(credentials.trust, name="registry", wall=wall, monotonic=monotonic, logger=log)
        self.store = store
        self._wall = wall
        self._mono = monotonic
        self._session = session
        self._own_session = session is None
        self._lock = threading.RLock()
        self._entries: dict[str, _Entry] = {}
        self._writes: queue.Queue[Callable[[RecordStore], None] | None] = queue.Queue()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="registry-sweep")
        self._sweeping = {"new": False, "retry": False}
        self._sweep_again = False
        self._decls: list[object] = []
        self.stats = RegistryStats()
        self._started = False

    # -- life cycle -------------------------------------------------------------------------

    def start(self) -> Registry:
        if self._started:
            return self
        self._load()
        if self._session is None:
            self._session = open_session(self.config.zenoh)
        s = self._session
        try:
            self._decls.append(s.declare_subscriber(keys.ALL_PADS_STATUS, self._on_status))
            self._decls.append(s.declare_queryable(keys.REGISTRY_PADS, self._on_pads_query))
            self._decls.append(s.declare_queryable(keys.REGISTRY_PAD_ANY, self._on_pad_query))
            # Last: history=True replays the tokens alive now, then delivers every change.
            self._decls.append(s.liveliness().declare_subscriber(keys.ALL_PADS_ALIVE, self._on_alive, history=True))
        except zenoh.ZError as exc:
            self.close()
            raise RegistryLinkError(f"cannot declare the registry's Zenoh entities: {exc}") from exc
        for target, name in ((self._writer, "registry-writer"), (self._ticker, "registry-tick")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        self._started = True
        return self

    def close(self) -> None:
        self._stop.set()
        for d in reversed(self._decls):
            try:
                d.undeclare()  # type: ignore[attr-defined]
            except zenoh.ZError:
                pass
        self._decls.clear()
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._writes.put(None)
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads.clear()
        self._drain_writes()
        if self._own_session and self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> Registry:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise RegistryLinkError("registry not started")
        return self._session

    def _load(self) -> None:
        """Warm the table from the store; nothing is online until its token says so."""
        self._retrying(self.store.mark_all_offline)
        with self._lock:
            for rec in self.store.records():
                e = _Entry(pad_id=rec.pad_id, online=False, info=rec.info, status=rec.last_status,
                           first_seen_s=rec.first_seen_s, last_seen_s=rec.last_seen_s)
                if rec.last_status is not None:
                    e.last_sample = (rec.last_status.state, rec.last_status.ready, False)
                e.changed()
                self._entries[rec.pad_id] = e

    # -- store writes (one thread) -----------------------------------------------------------

    def _write(self, op: Callable[[RecordStore], None]) -> None:
        self._writes.put(op)

    def _drain_writes(self) -> None:
        ops: list[Callable[[RecordStore], None]] = []
        while True:
            try:
                op = self._writes.get_nowait()
            except queue.Empty:
                break
            if op is not None:
                ops.append(op)
        self._apply(ops)

    def _apply(self, ops: list[Callable[[RecordStore], None]]) -> None:
        if not ops:
            return

        def run() -> None:
            with self.store.batch():
                for op in ops:
                    op(self.store)

        try:
            self._retrying(run)
        except Exception:  # the writer must survive a bad batch; the table in memory stays right
            log.exception("store write of %d operations failed", len(ops))

    def _retrying(self, fn: Callable[[], object]) -> None:
        """``fn()``, again when it lost a deadlock with another replica (every write is
        idempotent, so running a whole batch twice stores what running it once does)."""
        for attempt in range(CONFLICT_RETRIES):
            try:
                fn()
                return
            except StorageConflict as exc:
                if attempt == CONFLICT_RETRIES - 1:
                    raise
                with self._lock:
                    self.stats.store_conflicts += 1
                log.debug("store conflict, running the batch again: %s", exc)
                time.sleep(0.01 * (attempt + 1))

    def _writer(self) -> None:
        while True:
            op = self._writes.get()
            if op is None:
                return
            ops = [op]
            while len(ops) < 2000:
                try:
                    nxt = self._writes.get_nowait()
                except queue.Empty:
                    break
                if nxt is None:
                    self._apply(ops)
                    return
                ops.append(nxt)
            self._apply(ops)

    def flush(self, timeout_s: float = 5.0) -> None:
        """Wait until every queued write reached the store (tests, shutdown)."""
        done = threading.Event()
        self._write(lambda _s: done.set())
        done.wait(timeout_s)

    # -- discovery ---------------------------------------------------------------------------

    def _entry(self, pad_id: str) -> _Entry:
        e = self._entries.get(pad_id)
        if e is None:
            e = self._entries[pad_id] = _Entry(pad_id=pad_id)
        return e

    def _on_alive(self, sample: zenoh.Sample) -> None:
        try:
            pad_id = keys.pad_id_from_key(str(sample.key_expr))
        except InvalidIdError as exc:
            log.warning("ignoring liveliness token %s: %s", sample.key_expr, exc)
            return
        now = self._wall()
        if sample.kind == zenoh.SampleKind.PUT:
            with self._lock:
                e = self._entry(pad_id)
                e.online = True
                e.last_seen_s = max(e.last_seen_s, now)
                e.info_wanted = True  # a pad that comes back may have new geometry
                e.info_next_try_mono = 0.0
                e.info_backoff_s = 0.0
                e.changed()
                # queued under the lock, as everywhere here: whoever sees the change in the
                # table and then flushes the store finds it written
                if e.info is not None:
                    self._write(lambda st: st.set_online(pad_id, True, now))
            log.debug("token of pad %s", pad_id)
            self._sweep("new")
        else:
            with self._lock:
                e = self._entries.get(pad_id)
                if e is None:
                    return
                if e.info is None:  # never verified: forget it (a bogus token leaves nothing behind)
                    del self._entries[pad_id]
                    return
                e.online = False
                e.last_seen_s = max(e.last_seen_s, now)
                e.changed()
                sample_ = self._history_sample(e, now, force=True)

                def op(st: RecordStore) -> None:
                    st.set_online(pad_id, False, now)
                    if sample_ is not None:
                        st.append_history(pad_id, *sample_)

                self._write(op)
            log.info("pad %s offline", pad_id)

    def _sweep(self, slot: str) -> None:
        """Start a sweep in ``slot`` ("new" or "retry") unless one is running there; a "new"
        request while its sweep runs makes it run once more when done (the new pad may have
        declared its queryable after the running sweep's query went out)."""
        with self._lock:
            if self._stop.is_set():
                return
            if self._sweeping[slot]:
                if slot == "new":
                    self._sweep_again = True
                return
            self._sweeping[slot] = True
        try:
            self._pool.submit(self._sweep_now, slot)
        except RuntimeError:  # pool shut down: closing
            with self._lock:
                self._sweeping[slot] = False

    def _sweep_now(self, slot: str) -> None:
        while True:
            started = self._mono()
            with self._lock:
                self.stats.sweeps += 1
                if slot == "new":
                    self._sweep_again = False
            found: set[str] = set()
            try:
                # a new pad answers within milliseconds: the "new" slot does not wait for stragglers
                # (a silent queryable), the retry slot gives them the full info timeout
                timeout_s = min(NEW_SWEEP_TIMEOUT_S, self.config.info_timeout_s) if slot == "new" else self.config.info_timeout_s
                for reply in self.session.get(keys.ALL_PADS_INFO, timeout=timeout_s,
                                              consolidation=zenoh.ConsolidationMode.NONE):
                    if self._stop.is_set():
                        break
                    if reply.ok is None:
                        continue
                    pid = self._take_info(str(reply.ok.key_expr), reply.ok.payload.to_bytes())
                    if pid is not None:
                        found.add(pid)
            except zenoh.ZError as exc:
                log.warning("info sweep failed: %s", exc)
            except Exception:
                log.exception("info sweep failed")
            self._fetch_statuses(found)
            mono = self._mono()
            first_miss = False
            with self._lock:
                for e in self._entries.values():
                    # ids that were due and did not answer back off (doubling, capped)
                    if e.info_wanted and e.pad_id not in found and e.info_next_try_mono <= started:
                        first_miss = first_miss or e.info_backoff_s == 0.0
                        e.info_backoff_s = min(MAX_BACKOFF_S, max(self.config.info_retry_s, 2 * e.info_backoff_s))
                        e.info_next_try_mono = mono + e.info_backoff_s
                        self.stats.info_failed += 1
                # a new token whose pad did not answer its first sweep gets one more at once: its
                # queryable may not have been routed yet when the query went out, and the retry
                # slot can be busy for a whole info timeout (a silent queryable holding it) before
                # it asks again (measured under a token flood: discovered after 2.5 s, not 0.7 s)
                again = slot == "new" and (self._sweep_again or first_miss) and not self._stop.is_set()
                if not again:
                    self._sweeping[slot] = False
                    return

    def _take_info(self, key: str, raw: bytes) -> str | None:
        """One sweep reply: the pad id if it verified as that pad's signed info."""
        try:
            pad_id = keys.pad_id_from_key(key)
            v = self.verifier.verify(raw, PadInfo, key_expr=keys.pad_info(pad_id), role=Role.PAD, id=pad_id)
        except (InvalidIdError, TrustError):
            return None
        info = v.message
        if info.pad_id != pad_id:
            self.verifier.refusals.add("wrong-signer", f"info on {key} names pad {info.pad_id}")
            return None
        with self._lock:
            e = self._entry(pad_id)
            e.info_raw = v.raw
            e.info_backoff_s = 0.0
        self._set_info(info)
        return pad_id

    def _fetch_statuses(self, pad_ids: set[str]) -> None:
        """The latest status of the pads a sweep just found, after the sweep (so that taking
        thousands of info replies never waits on a round trip each): one get per pad for a
        few, one wildcard get for many."""
        if not pad_ids:
            return
        few = len(pad_ids) <= WILDCARD_STATUS_FROM
        for selector in sorted(keys.pad_status(p) for p in pad_ids) if few else [keys.ALL_PADS_STATUS]:
            try:
                for reply in self.session.get(selector, timeout=self.config.info_timeout_s,
                                              consolidation=zenoh.ConsolidationMode.NONE):
                    if self._stop.is_set():
                        return
                    if reply.ok is None:
                        continue
                    try:
                        pad_id = keys.pad_id_from_key(str(reply.ok.key_expr))
                    except InvalidIdError:
                        continue
                    if pad_id in pad_ids and self._take_status(pad_id, reply.ok.payload.to_bytes()) and few:
                        break
            except zenoh.ZError as exc:
                log.warning("status of %s: %s", selector, exc)

    def _take_status(self, pad_id: str, raw: bytes) -> bool:
        try:
            v = self.verifier.verify(raw, PadStatus, key_expr=keys.pad_status(pad_id), role=Role.PAD, id=pad_id)
        except TrustError as exc:
            if exc.cause != "duplicate":
                with self._lock:
                    self.stats.status_rejected += 1
            return False
        if v.message.pad_id != pad_id:
            self.verifier.refusals.add("wrong-signer", f"status on {pad_id}'s key names pad {v.message.pad_id}")
            with self._lock:
                self.stats.status_rejected += 1
            return False
        self._apply_status(v)
        return True

    def _set_info(self, info: PadInfo) -> None:
        now = self._wall()
        pad_id = info.pad_id
        with self._lock:
            self.stats.info_fetched += 1
            e = self._entry(pad_id)
            e.info = info
            e.info_wanted = False
            if e.first_seen_s is None:
                e.first_seen_s = now
            e.last_seen_s = max(e.last_seen_s, now)
            e.changed()
            online, status, rx, version = e.online, e.status, e.last_seen_s, _version(e.status_ver)
            # statuses that came before the info were kept but not sampled: the history starts now
            # (with a status received in this run; one loaded from the store is not news)
            sample_ = self._history_sample(e, now, force=True) if e.status_ver is not None else None

            def op(st: RecordStore) -> None:
                st.upsert_info(info, now)
                st.set_online(pad_id, online, now)
                if status is not None:
                    st.update_status(pad_id, status, rx, version)
                if sample_ is not None:
                    st.append_history(pad_id, *sample_)

            self._write(op)
        log.info("pad %s: info %r at %.6f,%.6f", pad_id, info.name, info.site.lat_deg, info.site.lon_deg)

    def _on_status(self, sample: zenoh.Sample) -> None:
        try:
            pad_id = keys.pad_id_from_key(str(sample.key_expr))
        except InvalidIdError:
            with self._lock:
                self.stats.status_rejected += 1
            self.verifier.refusals.add("bad-key", str(sample.key_expr))
            return
        self._take_status(pad_id, sample.payload.to_bytes())

    def _apply_status(self, v: Verified[PadStatus]) -> None:
        status = v.message
        pad_id = status.pad_id
        now, mono = self._wall(), self._mono()
        with self._lock:
            self.stats.status_received += 1
            e = self._entry(pad_id)
            cur = e.status_ver
            # order by the signed (epoch, seq): the verifier let a new epoch through only when newer
            if cur is not None and v.epoch == cur.epoch and v.seq < cur.seq:
                return  # an older status arriving late (e.g. the get racing the publisher)
            e.status = status
            e.status_ver = v
            e.status_rx_mono = mono
            e.last_seen_s = max(e.last_seen_s, now)
            e.changed()
            if e.info is None:
                # Status from a pad whose info we lack: the ticker sweeps for its geometry.
                e.info_wanted = True
                return
            sample_ = self._history_sample(e, now)
            version = (v.epoch, v.seq)

            def op(st: RecordStore) -> None:
                st.update_status(pad_id, status, now, version)
                if sample_ is not None:
                    st.append_history(pad_id, *sample_)

            self._write(op)  # under the lock: the store sees the statuses in the table's order

    def _history_sample(self, e: _Entry, now: float, force: bool = False) -> tuple[StatusSample, StatusVersion | None] | None:
        """Called under the lock: the sample to append now, if any, with the (epoch, seq) of
        the status it was made from.

        Unforced, a status is sampled when (state, ready, online) changed or when it is the
        first in a new ``history_interval_s`` slot of the *pad's* clock. Replicas that receive
        the same statuses so pick the same ones, and the store keeps one row per (pad, epoch,
        seq, online) however many replicas wrote it."""
        if e.status is None:
            return None
        state = e.status.state
        ready = e.status.ready and e.online
        key = (state, ready, e.online)
        bucket = int(e.status.stamp_s // self.config.history_interval_s)
        if not force and key == e.last_sample and bucket == e.last_sample_bucket:
            return None
        version = _version(e.status_ver)
        e.last_sample = key
        e.last_sample_mono = self._mono()
        e.last_sample_bucket = bucket
        e.last_sample_version = version
        return StatusSample(stamp_s=now, state=state, ready=ready, online=e.online), version

    def _ticker(self) -> None:
        next_prune = self._mono()
        while not self._stop.wait(DEFAULT_TICK_S):
            mono = self._mono()
            now = self._wall()
            if mono >= next_prune:
                next_prune = mono + PRUNE_EVERY_S
                self._prune(now - self.config.history_keep_s)
            retry = False
            with self._lock:
                for e in self._entries.values():
                    if e.info_wanted and mono >= e.info_next_try_mono:
                        retry = True
                    # a pad that is online but publishes nothing still gets a sample every
                    # SILENT_SAMPLE_INTERVALS intervals (the statuses' own slots come first)
                    if e.online and e.info is not None and \
                            mono - e.last_sample_mono >= SILENT_SAMPLE_INTERVALS * self.config.history_interval_s:
                        previous = e.last_sample_version
                        s = self._history_sample(e, now, force=True)
                        if s is not None:
                            # the same status sampled again: a row of this replica's own
                            ver = None if s[1] == previous else s[1]
                            self._write(lambda st, p=e.pad_id, s=s[0], ver=ver: st.append_history(p, s, ver))
            if retry:
                self._sweep("retry")

    def _prune(self, cutoff_s: float) -> None:
        """Retention, from the ticker: the store deletes in batches of short transactions, in
        between the writer's (so the writer never waits for one long delete)."""
        try:
            n = self.store.prune_history(cutoff_s)
        except Exception:
            log.exception("pruning history before %.0f failed", cutoff_s)
            return
        with self._lock:
            self.stats.history_pruned += n
        if n:
            log.info("pruned %d history samples", n)

    # -- answers -----------------------------------------------------------------------------

    def _candidates(self) -> list[Candidate]:
        mono = self._mono()
        with self._lock:
            return [
                Candidate(e.record, None if e.status_rx_mono is None else mono - e.status_rx_mono)
                for e in self._entries.values()
                if e.record is not None
            ]

    def query(self, query: RegistryQuery) -> RegistryAnswer:
        pads = select_pads(self._candidates(), query, max_status_age_s=self.config.max_status_age_s)
        with self._lock:
            self.stats.queries += 1
        return RegistryAnswer.model_construct(query=query, pads=pads, schema_version=1)

    def signed(self, message, key_expr: str) -> bytes:
        """``message`` signed by the registry's key for ``key_expr`` (what goes on the wire)."""
        return self._signer.sign_message(message, key_expr)

    def query_params(self, params: dict[str, str]) -> RegistryAnswer:
        """Raises MessageValidationError for bad parameters."""
        return self.query(RegistryQuery.from_params(params))

    def record(self, pad_id: str) -> RegistryPadRecord | None:
        with self._lock:
            e = self._entries.get(pad_id)
            return None if e is None else e.record

    def pad_history(self, pad_id: str, since_s: float | None = None, limit: int = DEFAULT_HISTORY_LIMIT) -> RegistryPadHistory | None:
        rec = self.record(pad_id)
        if rec is None:
            return None
        self.flush()
        return RegistryPadHistory(record=rec, history=self.store.history(pad_id, since_s, limit))

    def is_ready(self, pad_id: str) -> bool:
        mono = self._mono()
        with self._lock:
            e = self._entries.get(pad_id)
            if e is None or e.record is None:
                return False
            age = None if e.status_rx_mono is None else mono - e.status_rx_mono
            return is_ready(Candidate(e.record, age), self.config.max_status_age_s)

    def snapshot_stats(self) -> RegistryStats:
        mono = self._mono()
        with self._lock:
            s = RegistryStats(**vars(self.stats))
            s.pads = sum(1 for e in self._entries.values() if e.record is not None)
            s.unknown_ids = sum(1 for e in self._entries.values() if e.info is None)
            s.refused = self.verifier.refusals.snapshot()
            s.online = sum(1 for e in self._entries.values() if e.online)
            s.ready = sum(
                1 for e in self._entries.values()
                if e.record is not None and is_ready(
                    Candidate(e.record, None if e.status_rx_mono is None else mono - e.status_rx_mono),
                    self.config.max_status_age_s)
            )
        s.write_queue = self._writes.qsize()
        return s

    def dashboard_url(self, rec: RegistryPadRecord) -> str | None:
        if rec.info.dashboard_url:
            return rec.info.dashboard_url
        t = self.config.dashboard_url_template
        return t.format(pad_id=rec.pad_id) if t else None

    # -- Zenoh queryables ---------------------------------------------------------------------

    def _on_pads_query(self, query: zenoh.Query) -> None:
        try:
            params = dict(query.parameters)
            answer = self.query_params(params)
        except MessageValidationError as exc:
            with self._lock:
                self.stats.bad_queries += 1
            query.reply_err(self.signed(error_reply(exc), keys.REGISTRY_PADS))
            return
        query.reply(keys.REGISTRY_PADS, self.signed(answer, keys.REGISTRY_PADS))

    def _on_pad_query(self, query: zenoh.Query) -> None:
        key = str(query.key_expr)
        pad_id = key.rsplit("/", 1)[-1]
        wildcard = "*" in key or "$" in key
        try:
            if not wildcard:
                keys.validate_id(pad_id, "pad id")
            since_s, limit = parse_history_params(dict(query.parameters))
        except (InvalidIdError, MessageValidationError) as exc:
            with self._lock:
                self.stats.bad_queries += 1
            query.reply_err(self.signed(error_reply(exc, "bad registry pad query"), key))
            return
        if wildcard:
            # e.g. tland/registry/** or tland/registry/pad/*: one reply per known pad that matches.
            with self._lock:
                ids = sorted(e.pad_id for e in self._entries.values() if e.record is not None)
            for pid in ids:
                k = keys.registry_pad(pid)
                if query.key_expr.intersects(zenoh.KeyExpr(k)):
                    h = self.pad_history(pid, since_s, limit)
                    if h is not None:
                        query.reply(k, self.signed(h, k))
            return
        hist = self.pad_history(pad_id, since_s, limit)
        if hist is None:
            query.reply_err(self.signed(ErrorReply(error=f"unknown pad {pad_id!r}", details=["the registry has never seen this pad"]), key))
            return
        query.reply(keys.registry_pad(pad_id), self.signed(hist, keys.registry_pad(pad_id)))


def parse_history_params(params: dict[str, str]) -> tuple[float | None, int]:
    """``since`` (Unix seconds) and ``limit`` for a pad's history; MessageValidationError if bad."""
    errors: list[tuple[str, str]] = []
    known = {"since", "limit"}
    errors += [(k, f"unknown parameter (known: {', '.join(sorted(known))})") for k in params if k not in known]
    since: float | None = None
    limit = DEFAULT_HISTORY_LIMIT
    if "since" in params:
        try:
            since = float(params["since"])
            if since != since or since in (float("inf"), float("-inf")):
                raise ValueError
        except ValueError:
            errors.append(("since", f"expected Unix seconds, got {params['since']!r}"))
    if "limit" in params:
        try:
            limit = int(params["limit"])
            if not 1 <= limit <= MAX_HISTORY_LIMIT:
                errors.append(("limit", f"must be 1..{MAX_HISTORY_LIMIT}, got {limit}"))
        except ValueError:
            errors.append(("limit", f"expected an integer, got {params['limit']!r}"))
    if errors:
        raise MessageValidationError("history query", errors)
    return since, limit


__all__ = [
    "REGISTRY_DEFAULT_LIMIT",
    "Registry",
    "RegistryConfig",
    "RegistryStats",
    "error_reply",
    "parse_history_params",
]
