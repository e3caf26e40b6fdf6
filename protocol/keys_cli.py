"""``tland keys``: provision a fleet's device identities (see pad_service/README.md, "Trust").

    tland keys fleet-init --fleet FLEET [--out DIR]      fleet root key + trust store (trust.toml)
    tland keys new --role pad --id pad-01 [--out DIR]    a device key (0600) and its public key file
    tland keys sign --root DIR/fleet-root.key DIR/pad-01.pub [--days N]
                                                         the fleet root certifies a device key (.cert)
    tland keys show FILE                                 what a key / public key / certificate / trust store says
    tland keys revoke --trust DIR/trust.toml FINGERPRINT add a key to the trust store's revocations
    tland keys zenoh-acl --pad pad-01 --vehicle vehicle-01 --registry registry
                                                         the role-scoped zenoh access_control section
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from protocol import clikit, zenoh_acl
from protocol.trust import (
    DEFAULT_CERT_DAYS,
    Certificate,
    DeviceKey,
    KeyFileError,
    Role,
    TrustStore,
    fingerprint,
    load_public,
)

DEFAULT_OUT = "."


def _refuse_overwrite(*paths: Path, force: bool) -> None:
    for p in paths:
        if p.exists() and not force:
            raise KeyFileError(f"{p} exists; pass --force to replace it (devices signed by the old key stop verifying)")


def _fleet_init(a: argparse.Namespace) -> int:
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    kp, tp = out / "fleet-root.key", out / "trust.toml"
    _refuse_overwrite(kp, tp, force=a.force)
    root = DeviceKey.generate(Role.ROOT, a.fleet)
    root.save(kp)
    TrustStore(a.fleet, root.public_key).save(tp)
    print(f"fleet {a.fleet}: root key {kp} (mode 0600; keep it offline), trust store {tp} (copy to every device)")
    print(f"root public key fingerprint {fingerprint(root.public_key)}")
    return 0


def _new(a: argparse.Namespace) -> int:
    out = Path(a.out)
    kp, pp = out / f"{a.id}.key", out / f"{a.id}.pub"
    _refuse_overwrite(kp, pp, force=a.force)
    k = DeviceKey.generate(a.role, a.id)
    k.save(kp)
    k.save_public(pp)
    print(f"{k.identity}: private key {kp} (mode 0600), public key {pp}")
    print(f"next: tland keys sign --root FLEET_DIR/fleet-root.key {pp}")
    return 0


def _sign(a: argparse.Namespace) -> int:
    root = DeviceKey.load(a.root)
    if root.role is not Role.ROOT:
        raise KeyFileError(f"{a.root} is a {root.role.value} key, not a fleet root")
    ident = load_public(a.public)
    cert = Certificate.issue(root, root.id, ident, days=a.days)
    cp = Path(a.out) if a.out else Path(a.public).with_suffix(".cert")
    cert.save(cp)
    print(f"certified {ident} in fleet {root.id} until {time.strftime('%Y-%m-%d', time.gmtime(cert.not_after_s))}: {cp}")
    print("install it next to the device's key file (same name, .cert)")
    return 0


def _show(a: argparse.Namespace) -> int:
    import tomllib
    p = Path(a.file)
    try:
        d = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise KeyFileError(f"{p} cannot be read: {exc}") from None
    if "private_key" in d:
        k = DeviceKey.load(p)
        print(f"private key of {k.identity}")
    elif "public_key" in d:
        print(f"public key of {load_public(p)}")
    elif "certificate" in d:
        c = Certificate.load(p)
        print(f"certificate: {c.identity} in fleet {c.fleet}, valid "
              f"{time.strftime('%Y-%m-%d', time.gmtime(c.not_before_s))} .. {time.strftime('%Y-%m-%d', time.gmtime(c.not_after_s))}")
    elif "fleet" in d:
        t = TrustStore.load(p)
        print(f"trust store of fleet {t.fleet}")
        if t.root_public_key:
            print(f"  root key {fingerprint(t.root_public_key)}")
        for i in t.pinned:
            print(f"  pinned {i}")
        for r in sorted(t.revoked):
            print(f"  revoked {r}")
    else:
        raise KeyFileError(f"{p} is not a tland key, certificate or trust store")
    return 0


def _revoke(a: argparse.Namespace) -> int:
    t = TrustStore.load(a.trust)
    fp = a.fingerprint
    if Path(fp).is_file():
        fp = load_public(fp).fingerprint
    TrustStore(t.fleet, t.root_public_key, t.pinned, t.revoked | {fp}).save(a.trust)
    print(f"{a.trust}: key {fp} revoked; copy the trust store to every device (they reload it at start)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = clikit.parser("tland keys", __doc__)
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    fi = sub.add_parser("fleet-init", help="create the fleet root key and the trust store")
    fi.add_argument("--fleet", required=True, help="fleet id (goes into every certificate)")
    fi.add_argument("--out", default=DEFAULT_OUT, help="directory for fleet-root.key and trust.toml")
    fi.add_argument("--force", action="store_true", help="replace existing files")
    fi.set_defaults(fn=_fleet_init)
    n = sub.add_parser("new", help="create a device key pair")
    n.add_argument("--role", required=True, choices=[r.value for r in Role if r is not Role.ROOT], help="the device's role")
    n.add_argument("--id", required=True, help="the device id (pad id, vehicle id or registry id)")
    n.add_argument("--out", default=DEFAULT_OUT, help="directory for ID.key (0600) and ID.pub")
    n.add_argument("--force", action="store_true", help="replace existing files")
    n.set_defaults(fn=_new)
    s = sub.add_parser("sign", help="certify a device's public key with the fleet root")
    s.add_argument("public", help="the device's ID.pub")
    s.add_argument("--root", required=True, help="the fleet root key (fleet-root.key)")
    s.add_argument("--days", type=clikit.positive_float, default=DEFAULT_CERT_DAYS, help="validity in days")
    s.add_argument("--out", default=None, help="certificate file (default: ID.cert next to ID.pub)")
    s.set_defaults(fn=_sign)
    sh = sub.add_parser("show", help="describe a key, public key, certificate or trust store file")
    sh.add_argument("file", help="a .key, .pub, .cert or trust store (.toml) file")
    sh.set_defaults(fn=_show)
    r = sub.add_parser("revoke", help="add a key fingerprint (or an ID.pub) to a trust store's revocations")
    r.add_argument("fingerprint", help="16-hex fingerprint (tland keys show) or a .pub file")
    r.add_argument("--trust", required=True, help="the trust store to edit")
    r.set_defaults(fn=_revoke)
    zenoh_acl.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    try:
        return a.fn(a)
    except KeyFileError as exc:
        print(f"tland keys: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # a bad id
        print(f"tland keys: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
