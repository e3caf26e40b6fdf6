"""Device identities and signed messages: the one place that touches key bytes.

Model (DESIGN.md, "Trust"; issue 14):

    fleet root key ──signs──► Certificate(fleet, role, id, public key, validity)
    device key (pad | vehicle | registry, one per device) ──signs──► every message it sends
    trust store (one TOML file): fleet id, the root's public key, pinned device keys, revocations

Wire format of a signed message (the signature covers the exact bytes sent, never a
re-serialisation)::

    b"tland.sig1\\n" + header_json + b"\\n" + payload + signature (64 bytes, Ed25519)

    header = {"kind": "PadStatus", "key": "tland/pad/pad-01/status", "role": "pad", "id": "pad-01",
              "epoch": "<16 hex, random per start>", "seq": 17, "ts": 1765939400.123456,
              "cert": "<base64 certificate, when the trust store does not pin the key>"}

``kind`` and ``key`` bind a message to its type and its Zenoh key (a signed PhaseHint cannot be
replayed as a release, nor a status of one pad on another's key). Freshness: each signer counts
``seq`` up within its ``epoch``; a :class:`Verifier` keeps, per signer, the current epoch, the
highest seq and a window of recently seen ones (so small reordering between a put and a query is
fine and a replay is not), plus a timestamp window. A new epoch (a restart) is accepted when its
stamp is newer than the last accepted one, so an old epoch's messages cannot come back and a
huge seq can only come from the signer itself and pins nothing beyond its own epoch.

:func:`Verifier.verify` returns :class:`Verified` — a different type from the bare message —
and raises :class:`TrustError` (with a short ``cause`` for counting) for everything else.
Refusals are counted per cause and logged once per cause per minute (:class:`Refusals`).
"""

from __future__ import annotations

import base64
import dataclasses
import enum
import hashlib
import json
import logging
import math
import os
import secrets
import threading
import time
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any, Generic, TypeVar

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey
from pydantic import BaseModel

from protocol.errors import ProtocolError
from protocol.keys import validate_id
from protocol.messages import parse

log = logging.getLogger("tland.trust")

MAGIC = b"tland.sig1\n"
CERT_MAGIC = b"tland.cert1\n"
SIG_LEN = 64
MAX_HEADER = 4096
DEFAULT_WINDOW_S = 30.0
"""A signed message stamped further than this from the receiver's clock is refused."""
REPLAY_WINDOW = 256
"""How far below the highest seq a not-yet-seen seq is still accepted (reordering)."""
DEFAULT_CERT_DAYS = 365
LOG_EVERY_S = 60.0
MAX_SIGNERS = 4096
"""Freshness state kept for at most this many signers (only verified ones get one)."""

M = TypeVar("M", bound=BaseModel)

HOW_TO_MAKE = ("make one with `tland keys fleet-init --out DIR` (fleet root + trust store) and "
               "`tland keys new --role ROLE --id ID --out DIR` then `tland keys sign --root DIR/fleet-root.key DIR/ID.pub`")


class TrustError(ProtocolError):
    """A message, key, certificate or trust store that must not be trusted. ``cause`` is short and
    stable (for counters): unsigned, malformed, bad-signature, unknown-signer, wrong-signer,
    revoked, expired-cert, stale, future, replay, duplicate, old-epoch, wrong-key, wrong-kind."""

    def __init__(self, cause: str, detail: str = ""):
        self.cause = cause
        super().__init__(f"{cause}: {detail}" if detail else cause)


class KeyFileError(TrustError):
    """A key, certificate or trust store file that is missing or unreadable."""

    def __init__(self, detail: str):
        super().__init__("key-file", detail)
        self.args = (detail,)

    def __str__(self) -> str:
        return self.args[0]


class Role(str, enum.Enum):
    PAD = "pad"
    VEHICLE = "vehicle"
    REGISTRY = "registry"
    ROOT = "root"


def _b64(b: bytes) -> str:
    return base64.b64encode(b).decode()


def _unb64(s: str, what: str) -> bytes:
    try:
        return base64.b64decode(s, validate=True)
    except (ValueError, TypeError) as exc:
        raise TrustError("malformed", f"{what} is not base64") from exc


def fingerprint(public_key: bytes) -> str:
    """Short id of a public key (first 16 hex of its SHA-256), as shown by `tland keys show`."""
    return hashlib.sha256(public_key).hexdigest()[:16]


def _pub_raw(k: Ed25519PublicKey) -> bytes:
    from cryptography.hazmat.primitives.serialization import Encoding, PublicFormat
    return k.public_bytes(Encoding.Raw, PublicFormat.Raw)


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise KeyFileError(f"{what} {path} does not exist; {HOW_TO_MAKE}") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"{what} {path} cannot be read: {exc}") from None


def _toml_str(v: str) -> str:
    return json.dumps(v)  # a JSON string is a valid TOML basic string


# --------------------------------------------------------------------------------------------
# keys and certificates
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Identity:
    """Who signed: role, id and the public key (raw 32 bytes)."""

    role: Role
    id: str
    public_key: bytes

    @property
    def fingerprint(self) -> str:
        return fingerprint(self.public_key)

    def __str__(self) -> str:
        return f"{self.role.value} {self.id} ({self.fingerprint})"


class DeviceKey:
    """A device's private key with its role and id. File: TOML, mode 0600."""

    def __init__(self, role: Role | str, id: str, private: Ed25519PrivateKey):
        self.role = Role(role)
        self.id = validate_id(id, f"{self.role.value} id")
        self._private = private
        self.public_key = _pub_raw(private.public_key())

    @classmethod
    def generate(cls, role: Role | str, id: str) -> DeviceKey:
        return cls(role, id, Ed25519PrivateKey.generate())

    @property
    def identity(self) -> Identity:
        return Identity(self.role, self.id, self.public_key)

    def sign_raw(self, data: bytes) -> bytes:
        return self._private.sign(data)

    def save(self, path: Path | str) -> Path:
        from cryptography.hazmat.primitives.serialization import Encoding, NoEncryption, PrivateFormat
        raw = self._private.private_bytes(Encoding.Raw, PrivateFormat.Raw, NoEncryption())
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        text = (f"# tland device private key: keep secret (mode 0600)\nrole = {_toml_str(self.role.value)}\n"
                f"id = {_toml_str(self.id)}\nprivate_key = {_toml_str(_b64(raw))}\n")
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(path, 0o600)
        return path

    def save_public(self, path: Path | str) -> Path:
        path = Path(path)
        path.write_text(f"# tland device public key\nrole = {_toml_str(self.role.value)}\nid = {_toml_str(self.id)}\n"
                        f"public_key = {_toml_str(_b64(self.public_key))}\n")
        return path

    @classmethod
    def load(cls, path: Path | str) -> DeviceKey:
        path = Path(path)
        d = _read_toml(path, "key file")
        try:
            mode = path.stat().st_mode & 0o077
        except OSError:
            mode = 0
        if mode:
            raise KeyFileError(f"key file {path} is readable by others (mode {oct(path.stat().st_mode & 0o777)}); chmod 600 it")
        try:
            raw = _unb64(d["private_key"], "private_key")
            return cls(d["role"], d["id"], Ed25519PrivateKey.from_private_bytes(raw))
        except (KeyError, ValueError, TypeError) as exc:
            raise KeyFileError(f"key file {path} is not a tland device key ({exc})") from None


def load_public(path: Path | str) -> Identity:
    d = _read_toml(Path(path), "public key file")
    try:
        pub = _unb64(d["public_key"], "public_key")
        Ed25519PublicKey.from_public_bytes(pub)
        return Identity(Role(d["role"]), validate_id(d["id"]), pub)
    except (KeyError, ValueError, TypeError) as exc:
        raise KeyFileError(f"{path} is not a tland public key file ({exc})") from None


@dataclasses.dataclass(frozen=True)
class Certificate:
    """The fleet root's signed statement: this public key is device ``role``/``id`` of ``fleet``
    from ``not_before_s`` to ``not_after_s`` (Unix time). ``raw`` is the exact signed bytes."""

    fleet: str
    identity: Identity
    not_before_s: float
    not_after_s: float
    raw: bytes
    signature: bytes

    def to_text(self) -> str:
        return _b64(self.raw + self.signature)

    @classmethod
    def from_text(cls, text: str) -> Certificate:
        blob = _unb64(text.strip(), "certificate")
        if not blob.startswith(CERT_MAGIC) or len(blob) <= len(CERT_MAGIC) + SIG_LEN:
            raise TrustError("malformed", "not a tland certificate")
        raw, sig = blob[:-SIG_LEN], blob[-SIG_LEN:]
        try:
            d = json.loads(raw[len(CERT_MAGIC):])
            ident = Identity(Role(d["role"]), validate_id(d["id"]), _unb64(d["public_key"], "public_key"))
            return cls(str(d["fleet"]), ident, float(d["not_before_s"]), float(d["not_after_s"]), raw, sig)
        except (ValueError, KeyError, TypeError) as exc:
            raise TrustError("malformed", f"certificate: {exc}") from None

    @classmethod
    def issue(cls, root: DeviceKey, fleet: str, identity: Identity, *, days: float = DEFAULT_CERT_DAYS,
              now_s: float | None = None) -> Certificate:
        if root.role is not Role.ROOT:
            raise TrustError("wrong-signer", f"certificates are signed by the fleet root, not a {root.role.value} key")
        t0 = time.time() if now_s is None else now_s
        body = {"fleet": fleet, "role": identity.role.value, "id": identity.id, "public_key": _b64(identity.public_key),
                "not_before_s": t0 - 300.0, "not_after_s": t0 + days * 86400.0}
        raw = CERT_MAGIC + json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
        return cls(fleet, identity, body["not_before_s"], body["not_after_s"], raw, root.sign_raw(raw))

    def save(self, path: Path | str) -> Path:
        path = Path(path)
        path.write_text(f"# tland device certificate (fleet {self.fleet}): {self.identity}\n"
                        f"certificate = {_toml_str(self.to_text())}\n")
        return path

    @classmethod
    def load(cls, path: Path | str) -> Certificate:
        d = _read_toml(Path(path), "certificate file")
        try:
            return cls.from_text(d["certificate"])
        except (KeyError, TrustError) as exc:
            raise KeyFileError(f"{path} is not a tland certificate ({exc})") from None


# --------------------------------------------------------------------------------------------
# trust store
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TrustStore:
    """Who this device believes. File (TOML)::

        fleet = "fleet-a"
        root_public_key = "<base64>"                 # optional: certificates signed by it are trusted
        revoked = ["<fingerprint or base64 key>"]    # optional
        [[device]]                                   # optional: pinned keys (no certificate needed)
        role = "pad"
        id = "pad-01"
        public_key = "<base64>"
    """

    fleet: str
    root_public_key: bytes | None = None
    pinned: tuple[Identity, ...] = ()
    revoked: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        if self.root_public_key is None and not self.pinned:
            raise TrustError("key-file", "a trust store needs a root_public_key or at least one pinned [[device]]")

    @classmethod
    def load(cls, path: Path | str) -> TrustStore:
        d = _read_toml(Path(path), "trust store")
        try:
            root = _unb64(d["root_public_key"], "root_public_key") if "root_public_key" in d else None
            if root is not None:
                Ed25519PublicKey.from_public_bytes(root)
            pinned = tuple(Identity(Role(x["role"]), validate_id(x["id"]), _unb64(x["public_key"], "public_key"))
                           for x in d.get("device", []))
            revoked = frozenset(fingerprint(_unb64(r, "revoked")) if len(r) > 16 else r for r in d.get("revoked", []))
            return cls(str(d["fleet"]), root, pinned, revoked)
        except (KeyError, ValueError, TypeError, TrustError) as exc:
            raise KeyFileError(f"trust store {path} is invalid ({exc})") from None

    def save(self, path: Path | str) -> Path:
        lines = ["# tland fleet trust store: who this device believes", f"fleet = {_toml_str(self.fleet)}"]
        if self.root_public_key is not None:
            lines.append(f"root_public_key = {_toml_str(_b64(self.root_public_key))}")
        lines.append("revoked = [" + ", ".join(_toml_str(r) for r in sorted(self.revoked)) + "]")
        for p in self.pinned:
            lines += ["", "[[device]]", f"role = {_toml_str(p.role.value)}", f"id = {_toml_str(p.id)}",
                      f"public_key = {_toml_str(_b64(p.public_key))}"]
        path = Path(path)
        path.write_text("\n".join(lines) + "\n")
        return path

    def check(self, role: Role, id: str, public_key: bytes, cert: Certificate | None, now_s: float) -> Identity:
        """The identity if ``public_key`` is device ``role``/``id`` in this fleet, else TrustError."""
        if fingerprint(public_key) in self.revoked:
            raise TrustError("revoked", f"key {fingerprint(public_key)} of {role.value} {id} is revoked")
        for p in self.pinned:
            if p.role is role and p.id == id and p.public_key == public_key:
                return p
        if cert is None:
            raise TrustError("unknown-signer", f"{role.value} {id}: key not pinned and no certificate")
        if self.root_public_key is None:
            raise TrustError("unknown-signer", f"{role.value} {id}: not pinned (the trust store has no root)")
        try:
            Ed25519PublicKey.from_public_bytes(self.root_public_key).verify(cert.signature, cert.raw)
        except InvalidSignature:
            raise TrustError("bad-signature", f"certificate of {role.value} {id} is not signed by the fleet root") from None
        ci = cert.identity
        if cert.fleet != self.fleet or ci.role is not role or ci.id != id or ci.public_key != public_key:
            raise TrustError("wrong-signer", f"certificate is for {ci.role.value} {ci.id} of fleet {cert.fleet}, "
                                             f"message claims {role.value} {id}")
        if not cert.not_before_s <= now_s <= cert.not_after_s:
            raise TrustError("expired-cert", f"certificate of {role.value} {id} is not valid now")
        return ci


# --------------------------------------------------------------------------------------------
# signing
# --------------------------------------------------------------------------------------------


class Signer:
    """Signs every message a device sends: one epoch per start, one seq counter. Thread-safe."""

    def __init__(self, key: DeviceKey, cert: Certificate | None = None, *, wall: Callable[[], float] = time.time):
        if cert is not None and (cert.identity.public_key != key.public_key or cert.identity.role is not key.role
                                 or cert.identity.id != key.id):
            raise KeyFileError(f"the certificate is for {cert.identity}, the key is {key.identity}")
        self.key = key
        self.cert = cert
        self.epoch = secrets.token_hex(8)
        self._seq = 0
        self._lock = threading.Lock()
        self._wall = wall
        self._cert_text = cert.to_text() if cert is not None else None

    @property
    def identity(self) -> Identity:
        return self.key.identity

    @classmethod
    def load(cls, key_path: Path | str, cert_path: Path | str | None = None) -> Signer:
        """A key file and its certificate (default: the same name with ``.cert``, if it exists)."""
        key = DeviceKey.load(key_path)
        cp = Path(cert_path) if cert_path is not None else Path(key_path).with_suffix(".cert")
        cert = Certificate.load(cp) if (cert_path is not None or cp.exists()) else None
        return cls(key, cert)

    def sign(self, kind: str, key_expr: str, payload: bytes) -> bytes:
        with self._lock:
            self._seq += 1
            seq = self._seq
        header: dict[str, Any] = {"kind": kind, "key": key_expr, "role": self.key.role.value, "id": self.key.id,
                                  "epoch": self.epoch, "seq": seq, "ts": self._wall()}
        if self._cert_text is not None:
            header["cert"] = self._cert_text
        signed = MAGIC + json.dumps(header, separators=(",", ":")).encode() + b"\n" + payload
        return signed + self.key.sign_raw(signed)

    def sign_message(self, message: BaseModel, key_expr: str) -> bytes:
        return self.sign(type(message).__name__, key_expr, message.model_dump_json().encode())


# --------------------------------------------------------------------------------------------
# verifying
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Envelope:
    """A parsed but NOT verified signed message (what :func:`open_envelope` returns)."""

    kind: str
    key: str
    role: Role
    id: str
    epoch: str
    seq: int
    stamp_s: float
    cert: Certificate | None
    payload: bytes
    signed: bytes
    signature: bytes


def is_signed(raw: bytes) -> bool:
    return bytes(raw[:len(MAGIC)]) == MAGIC


_CERTS_PARSED: dict[str, Certificate] = {}


def _certificate(text: object) -> Certificate:
    """``Certificate.from_text``, remembered: every message of a device carries its certificate,
    and parsing it again for each (base64, JSON, the id check) cost a registry taking 2,000 pads'
    statuses a tenth of its time. Only the parse is remembered; the verifier still checks the
    certificate's signature (once per certificate) and its validity period (every message)."""
    if not isinstance(text, str):
        raise TrustError("malformed", "certificate is not a string")
    cert = _CERTS_PARSED.get(text)
    if cert is None:
        cert = Certificate.from_text(text)
        if len(_CERTS_PARSED) >= MAX_SIGNERS:
            _CERTS_PARSED.clear()
        _CERTS_PARSED[text] = cert
    return cert


def open_envelope(raw: bytes) -> Envelope:
    raw = bytes(raw)
    if not is_signed(raw):
        raise TrustError("unsigned", "not a signed message")
    if len(raw) < len(MAGIC) + SIG_LEN + 2:
        raise TrustError("malformed", "too short")
    signed, sig = raw[:-SIG_LEN], raw[-SIG_LEN:]
    nl = signed.find(b"\n", len(MAGIC), len(MAGIC) + MAX_HEADER)
    if nl < 0:
        raise TrustError("malformed", "no header")
    try:
        h = json.loads(signed[len(MAGIC):nl])
        seq, ts = h["seq"], h["ts"]
        if not (isinstance(seq, int) and 0 < seq < 2**63 and isinstance(ts, (int, float)) and math.isfinite(ts)):
            raise ValueError("seq/ts out of range")
        epoch = h["epoch"]
        if not (isinstance(epoch, str) and 8 <= len(epoch) <= 32):
            raise ValueError("bad epoch")
        role = Role(h["role"])
        cert = _certificate(h["cert"]) if h.get("cert") else None
        return Envelope(str(h["kind"]), str(h["key"]), role, validate_id(h["id"]), epoch, seq, float(ts), cert,
                        signed[nl + 1:], signed, sig)
    except TrustError:
        raise
    except (ValueError, KeyError, TypeError, ProtocolError) as exc:
        raise TrustError("malformed", f"header: {exc}") from None


@dataclasses.dataclass(frozen=True)
class Verified(Generic[M]):
    """A message whose signature, signer and freshness were checked. Only :class:`Verifier`
    makes these; code that acts on a message takes a ``Verified[...]``, never the bare model."""

    message: M
    signer: Identity
    epoch: str
    seq: int
    stamp_s: float
    raw: bytes


class Refusals:
    """Counts refusals per cause; logs the first of each cause, then at most once a minute with
    the count since (never once per message)."""

    def __init__(self, name: str, logger: logging.Logger = log, *, every_s: float = LOG_EVERY_S,
                 monotonic: Callable[[], float] = time.monotonic):
        self.name = name
        self.counts: dict[str, int] = {}
        self._last_log: dict[str, tuple[float, int]] = {}
        self._log = logger
        self._every = every_s
        self._mono = monotonic
        self._lock = threading.Lock()
        self.on_log: Callable[[str, int, str], None] | None = None
        """Called as ``on_log(cause, count_since_last, detail)`` whenever a cause is logged (an
        event log hooks in here: one event per cause per minute, never one per message)."""

    def add(self, cause: str, detail: str = "", *, log: bool = True) -> bool:
        """Count one; True when this one was logged."""
        now = self._mono()
        with self._lock:
            n = self.counts[cause] = self.counts.get(cause, 0) + 1
            if not log:
                return False
            last = self._last_log.get(cause)
            if last is not None and now - last[0] < self._every:
                return False
            since = n - (last[1] if last else 0)
            self._last_log[cause] = (now, n)
        self._log.warning("%s: refused %d message(s) (%s)%s", self.name, since, cause, f"; latest: {detail}" if detail else "")
        if self.on_log is not None:
            try:
                self.on_log(cause, since, detail)
            except Exception:  # an observer must not break verification
                log.exception("refusal observer failed")
        return True

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self.counts)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())


@dataclasses.dataclass
class _Fresh:
    epoch: str
    max_seq: int
    seen: set[int]
    last_ts: float


class Verifier:
    """Verifies signed messages against a trust store and tracks freshness per signer."""

    def __init__(self, trust: TrustStore, *, name: str = "verifier", window_s: float = DEFAULT_WINDOW_S,
                 wall: Callable[[], float] = time.time, monotonic: Callable[[], float] = time.monotonic,
                 logger: logging.Logger = log):
        self.trust = trust
        self.window_s = window_s
        self._wall = wall
        self.refusals = Refusals(name, logger, monotonic=monotonic)
        self._fresh: dict[tuple[Role, str, bytes], _Fresh] = {}
        self._certs: dict[bytes, Identity] = {}
        self._keys: dict[bytes, Ed25519PublicKey] = {}
        self._lock = threading.Lock()

    def verify(self, raw: bytes, model: type[M], *, key_expr: str | None, role: Role,
               id: str | None = None, fresh: bool = True, count: bool = True) -> Verified[M]:
        """Verify ``raw`` as a ``model`` signed by ``role``/``id`` (None: any id of that role)
        for ``key_expr`` (None: any key). ``fresh=False`` checks signature and signer only (a
        record forwarded by the registry: its age is the caller's business). Raises TrustError,
        counted (``count``) and logged once per cause."""
        try:
            return self._verify(raw, model, key_expr=key_expr, role=role, id=id, fresh=fresh)
        except TrustError as exc:
            if count:  # a duplicate is counted but not logged: a query racing a publication makes them
                self.refusals.add(exc.cause, str(exc), log=exc.cause != "duplicate")
            raise

    def _verify(self, raw: bytes, model: type[M], *, key_expr: str | None, role: Role, id: str | None,
                fresh: bool) -> Verified[M]:
        env = open_envelope(raw)
        if env.kind != model.__name__:
            raise TrustError("wrong-kind", f"a {env.kind} where a {model.__name__} belongs")
        if key_expr is not None and env.key != key_expr:
            raise TrustError("wrong-key", f"signed for {env.key}, received on {key_expr}")
        if env.role is not role or (id is not None and env.id != id):
            raise TrustError("wrong-signer", f"signed by {env.role.value} {env.id}, expected {role.value} {id or '*'}")
        now = self._wall()
        ident = self._identity(env, now)
        try:
            self._public_key(ident.public_key).verify(env.signature, env.signed)
        except InvalidSignature:
            raise TrustError("bad-signature", f"{env.role.value} {env.id}: signature does not verify") from None
        if fresh:
            skew = env.stamp_s - now
            if skew < -self.window_s:
                raise TrustError("stale", f"{env.role.value} {env.id}: stamped {skew:+.1f} s (window {self.window_s:g} s)")
            if skew > self.window_s:
                raise TrustError("future", f"{env.role.value} {env.id}: stamped {skew:+.1f} s (window {self.window_s:g} s)")
        try:
            msg = parse(model, env.payload)
        except ProtocolError as exc:
            raise TrustError("malformed", f"signed payload is not a valid {model.__name__}: {str(exc).splitlines()[0]}") from None
        if fresh:
            self._check_fresh(env, ident)
        return Verified(msg, ident, env.epoch, env.seq, env.stamp_s, bytes(raw))

    def _public_key(self, raw: bytes) -> Ed25519PublicKey:
        key = self._keys.get(raw)
        if key is None:
            key = Ed25519PublicKey.from_public_bytes(raw)
            with self._lock:
                if len(self._keys) >= MAX_SIGNERS:
                    self._keys.clear()
                self._keys[raw] = key
        return key

    def _identity(self, env: Envelope, now: float) -> Identity:
        if env.cert is not None:
            cached = self._certs.get(env.cert.raw + env.cert.signature)
            if cached is not None and cached.role is env.role and cached.id == env.id:
                if not env.cert.not_before_s <= now <= env.cert.not_after_s:
                    raise TrustError("expired-cert", f"certificate of {env.role.value} {env.id} is not valid now")
                if cached.fingerprint in self.trust.revoked:
                    raise TrustError("revoked", f"key of {env.role.value} {env.id} is revoked")
                return cached
            ident = self.trust.check(env.role, env.id, env.cert.identity.public_key, env.cert, now)
            with self._lock:
                if len(self._certs) > MAX_SIGNERS:
                    self._certs.clear()
                self._certs[env.cert.raw + env.cert.signature] = ident
            return ident
        for p in self.trust.pinned:
            if p.role is env.role and p.id == env.id:
                if p.fingerprint in self.trust.revoked:
                    raise TrustError("revoked", f"key of {env.role.value} {env.id} is revoked")
                return p
        raise TrustError("unknown-signer", f"{env.role.value} {env.id}: not pinned and no certificate")

    def _check_fresh(self, env: Envelope, ident: Identity) -> None:
        who = (env.role, env.id, ident.public_key)
        with self._lock:
            f = self._fresh.get(who)
            if f is None or env.epoch != f.epoch:
                if f is not None and env.stamp_s <= f.last_ts:
                    raise TrustError("old-epoch", f"{env.role.value} {env.id}: epoch {env.epoch} is older than the current one")
                if f is None and len(self._fresh) >= MAX_SIGNERS:
                    self._fresh.pop(next(iter(self._fresh)))
                self._fresh[who] = _Fresh(env.epoch, env.seq, {env.seq}, env.stamp_s)
                return
            if env.seq in f.seen:
                raise TrustError("duplicate", f"{env.role.value} {env.id}: seq {env.seq} seen before")
            if env.seq <= f.max_seq - REPLAY_WINDOW:
                raise TrustError("replay", f"{env.role.value} {env.id}: seq {env.seq} is far below {f.max_seq}")
            f.seen.add(env.seq)
            if env.seq > f.max_seq:
                f.max_seq = env.seq
                if len(f.seen) > 2 * REPLAY_WINDOW:
                    f.seen = {s for s in f.seen if s > f.max_seq - REPLAY_WINDOW}
            f.last_ts = max(f.last_ts, env.stamp_s)


# --------------------------------------------------------------------------------------------
# a device's credentials, as the services load them
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Credentials:
    """What a device needs to take part: its own signer and the fleet's trust store."""

    signer: Signer
    trust: TrustStore

    @property
    def identity(self) -> Identity:
        return self.signer.identity

    @classmethod
    def load(cls, key_path: Path | str | None, trust_path: Path | str | None, *, role: Role, id: str | None = None,
             what: str = "") -> Credentials:
        """Load and check a device key (of ``role``, and ``id`` if given) and a trust store; a
        clear KeyFileError that says how to make them otherwise."""
        where = f"{what}: " if what else ""
        if not key_path:
            raise KeyFileError(f"{where}no device key given (--key FILE); {HOW_TO_MAKE}")
        if not trust_path:
            raise KeyFileError(f"{where}no trust store given (--trust FILE); {HOW_TO_MAKE}")
        signer = Signer.load(key_path)
        if signer.key.role is not role:
            raise KeyFileError(f"{where}{key_path} is a {signer.key.role.value} key, a {role.value} key is needed")
        if id is not None and signer.key.id != id:
            raise KeyFileError(f"{where}{key_path} is the key of {role.value} {signer.key.id}, this is {role.value} {id}")
        trust = TrustStore.load(trust_path)
        if signer.cert is not None and signer.cert.fleet != trust.fleet:
            raise KeyFileError(f"{where}the certificate is for fleet {signer.cert.fleet}, the trust store is fleet {trust.fleet}")
        return cls(signer, trust)

    def verifier(self, name: str, **kw: Any) -> Verifier:
        return Verifier(self.trust, name=name, **kw)


class Fleet:
    """A fleet provisioned in one directory: root key, trust store, device keys made on demand.
    What ``tland keys`` does step by step, in one object, for simulation and tests (a field
    fleet's root key never lives next to its devices)::

        fleet = make_fleet(dir, pads=["pad-01"], vehicles=["uav-01"])
        fleet.key("pad-01")                       # key path (certificate beside it, .cert)
        fleet.credentials(Role.VEHICLE, "uav-01") # Credentials (one Signer per id per object)
        fleet.args("uav-01", Role.VEHICLE)        # ["--key", ..., "--trust", ...]
        fleet["trust"], fleet["root"], fleet["pad-01"]   # paths
    """

    def __init__(self, directory: Path | str, fleet_id: str = "fleet-dev"):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.root_path = self.dir / "fleet-root.key"
        self.trust = self.dir / "trust.toml"
        if self.root_path.exists():
            self._root = DeviceKey.load(self.root_path)
        else:
            self._root = DeviceKey.generate(Role.ROOT, fleet_id)
            self._root.save(self.root_path)
            TrustStore(fleet_id, self._root.public_key).save(self.trust)
        self.fleet_id = self._root.id
        self._creds: dict[tuple[Role, str], Credentials] = {}
        self._lock = threading.Lock()

    def key(self, id: str, role: Role | str = Role.PAD) -> Path:
        """The key file of device ``id`` (made and certified on first use)."""
        path = self.dir / f"{validate_id(id)}.key"
        with self._lock:
            if not path.exists():
                k = DeviceKey.generate(role, id)
                k.save_public(path.with_suffix(".pub"))
                Certificate.issue(self._root, self.fleet_id, k.identity).save(path.with_suffix(".cert"))
                k.save(path)
        return path

    def credentials(self, role: Role | str, id: str) -> Credentials:
        role = Role(role)
        c = self._creds.get((role, id))
        if c is None:
            c = self._creds[(role, id)] = Credentials(Signer.load(self.key(id, role)), TrustStore.load(self.trust))
        return c

    def vehicle(self, id: str) -> Credentials:
        return self.credentials(Role.VEHICLE, id)

    def signer(self, id: str, role: Role | str = Role.PAD) -> Signer:
        return self.credentials(role, id).signer

    def args(self, id: str, role: Role | str = Role.PAD) -> list[str]:
        """``--key FILE --trust FILE`` for a device's command line."""
        return ["--key", str(self.key(id, role)), "--trust", str(self.trust)]

    def read(self, model: type[M], raw: bytes, role: Role | str = Role.PAD) -> M:
        """The message in a signed payload, verified against this fleet (signature and signer;
        freshness is a receiver's business). TrustError if it does not verify."""
        return Verifier(TrustStore.load(self.trust), name="fleet.read").verify(
            raw, model, key_expr=None, role=Role(role), fresh=False).message

    def __getitem__(self, name: str) -> Path:
        if name == "trust":
            return self.trust
        if name == "root":
            return self.root_path
        path = self.dir / f"{name}.key"
        if not path.exists():
            raise KeyError(name)
        return path


def make_fleet(out: Path | str, *, fleet: str = "fleet-dev", pads: tuple[str, ...] | list[str] = (),
               vehicles: tuple[str, ...] | list[str] = (), registries: tuple[str, ...] | list[str] = ()) -> Fleet:
    """Provision a whole fleet in ``out`` (see :class:`Fleet`)."""
    f = Fleet(out, fleet)
    for role, ids in ((Role.PAD, pads), (Role.VEHICLE, vehicles), (Role.REGISTRY, registries)):
        for i in ids:
            f.key(i, role)
    return f


__all__ = [
    "Certificate", "Credentials", "DeviceKey", "Envelope", "Fleet", "Identity", "KeyFileError", "Refusals", "Role", "Signer",
    "TrustError", "TrustStore", "Verified", "Verifier", "fingerprint", "is_signed", "load_public", "make_fleet",
    "open_envelope",
]
