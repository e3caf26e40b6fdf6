"""Named operator accounts: who may act on the HTTP API, and who did.

In pad.toml, one table per person::

    [[http.operators]]
    name = "alice"
    role = "operator"        # or "viewer": may log in and watch, not act
    token_hash = "scrypt$16384$8$1$<salt hex>$<hash hex>"

``tland pad operator add NAME [--role operator|viewer] --config pad.toml`` makes a random token,
prints it once and appends the account with the token's salted hash (scrypt) to the config; the
token itself is stored nowhere. A request says ``Authorization: Bearer NAME:TOKEN`` (the
dashboard's login asks for both); every control action goes into the event log with the
operator's name. The single ``operator_token`` (``--operator-token``) still works, as the
account ``operator`` with the operator role.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import hmac
import re
import secrets
import threading

SCRYPT_N, SCRYPT_R, SCRYPT_P = 2**14, 8, 1
SALT_BYTES = 16
NAME_RE = re.compile(r"^[a-z][a-z0-9_.-]{0,31}$")
LEGACY_NAME = "operator"
CACHE_MAX = 256
SCRYPT_CONCURRENT = 2


class Role(str, enum.Enum):
    VIEWER = "viewer"
    OPERATOR = "operator"


@dataclasses.dataclass(frozen=True, kw_only=True)
class Operator:
    name: str
    role: Role
    token_hash: str = ""


class AuthRefused(Exception):
    """Not allowed: ``status`` 401 (who are you?) or 403 (not you / not allowed)."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def validate_name(name: str) -> str:
    if not NAME_RE.match(name):
        raise ValueError(f"operator name must be 1-32 of a-z 0-9 _ . - starting with a letter, got {name!r}")
    return name


def hash_token(token: str, *, salt: bytes | None = None) -> str:
    salt = salt if salt is not None else secrets.token_bytes(SALT_BYTES)
    h = hashlib.scrypt(token.encode(), salt=salt, n=SCRYPT_N, r=SCRYPT_R, p=SCRYPT_P, dklen=32)
    return f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}${salt.hex()}${h.hex()}"


def parse_hash(token_hash: str) -> tuple[int, int, int, bytes, bytes]:
    parts = token_hash.split("$")
    if len(parts) != 6 or parts[0] != "scrypt":
        raise ValueError("token_hash must be scrypt$N$r$p$<salt hex>$<hash hex> (from `tland pad operator add`)")
    try:
        n, r, p = int(parts[1]), int(parts[2]), int(parts[3])
        salt, digest = bytes.fromhex(parts[4]), bytes.fromhex(parts[5])
    except ValueError:
        raise ValueError("token_hash has a malformed number or hex field") from None
    if not (2**10 <= n <= 2**20 and n & (n - 1) == 0 and 1 <= r <= 32 and 1 <= p <= 16 and len(salt) >= 8 and len(digest) == 32):
        raise ValueError("token_hash parameters are out of range")
    return n, r, p, salt, digest


def verify_token(token: str, token_hash: str) -> bool:
    n, r, p, salt, digest = parse_hash(token_hash)
    got = hashlib.scrypt(token.encode(), salt=salt, n=n, r=r, p=p, dklen=len(digest), maxmem=2**27)
    return hmac.compare_digest(got, digest)


def new_token() -> str:
    return secrets.token_urlsafe(24)


class OperatorBook:
    """The accounts, and the check of one ``Authorization`` header. A scrypt check costs ~50 ms
    of CPU; a (name, token) pair that passed once is remembered (as a keyed digest) for the life
    of the process, so a logged-in dashboard costs nothing per action."""

    def __init__(self, accounts: tuple[Operator, ...] = (), legacy_token: str | None = None):
        self.accounts = {a.name: a for a in accounts}
        self.legacy_token = legacy_token
        self._key = secrets.token_bytes(32)
        self._ok: dict[bytes, Operator] = {}
        self._lock = threading.Lock()
        self._scrypt_slots = threading.BoundedSemaphore(SCRYPT_CONCURRENT)

    @property
    def enabled(self) -> bool:
        return bool(self.accounts) or self.legacy_token is not None

    def authenticate(self, authorization: str | None) -> Operator:
        if not self.enabled:
            raise AuthRefused(403, "operator controls are disabled (no operator accounts or token configured)")
        if not authorization:
            raise AuthRefused(401, "operator login required (Authorization: Bearer NAME:TOKEN)")
        scheme, _, cred = authorization.partition(" ")
        cred = cred.strip()
        if scheme.lower() != "bearer" or not cred:
            raise AuthRefused(401, "expected Authorization: Bearer NAME:TOKEN")
        name, sep, token = cred.partition(":")
        if not sep:
            name, token = LEGACY_NAME, cred
        if len(cred) > 512:
            raise AuthRefused(403, "wrong operator name or token")
        mac = hmac.new(self._key, f"{name}\0{token}".encode(), hashlib.sha256).digest()
        with self._lock:
            hit = self._ok.get(mac)
        if hit is not None:
            return hit
        op = self._check(name, token, cred)
        with self._lock:
            if len(self._ok) >= CACHE_MAX:
                self._ok.clear()
            self._ok[mac] = op
        return op

    def _check(self, name: str, token: str, cred: str) -> Operator:
        account = self.accounts.get(name)
        if account is not None:
            # Wrong guesses cost the guesser, not the pad: at most SCRYPT_CONCURRENT checks at once.
            if not self._scrypt_slots.acquire(blocking=False):
                raise AuthRefused(429, "too many login attempts at once; try again")
            try:
                if verify_token(token, account.token_hash):
                    return account
            except (ValueError, MemoryError):
                pass
            finally:
                self._scrypt_slots.release()
            raise AuthRefused(403, "wrong operator name or token")
        legacy = self.legacy_token
        if legacy is not None and (hmac.compare_digest(cred.encode(), legacy.encode())
                                   or (name == LEGACY_NAME and hmac.compare_digest(token.encode(), legacy.encode()))):
            return Operator(name=LEGACY_NAME, role=Role.OPERATOR)
        raise AuthRefused(403, "wrong operator name or token" if self.accounts else "wrong operator token")


def account_toml(name: str, role: Role, token_hash: str) -> str:
    return f'\n[[http.operators]]\nname = "{name}"\nrole = "{role.value}"\ntoken_hash = "{token_hash}"\n'
