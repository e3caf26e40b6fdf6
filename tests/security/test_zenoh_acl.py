"""Role-scoped Zenoh access control (issue 14, item 3), live on loopback with mutual TLS.

A fleet CA (made here with ``cryptography``) signs one certificate per device, CN = its id. The
fleet's router is a real ``tland registry router`` process loading
``protocol/zenoh_examples/router.json5`` as shipped (only the certificate paths made absolute);
pads, vehicles and the registry are zenoh sessions in client mode built from the example client
files with their own certificates. Each attack is made by a fleet member with a valid
certificate whose role does not own the keys it uses; observers are other members, and a
sentinel from a member entitled to the same path shows the message would have arrived by then.

Every attack also runs against the same network with access control switched off, where it
must succeed: the probes see what they claim to see. A listening pad loading
``pad_service/examples/zenoh-mtls.json5`` (no router) is checked the same way.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import httpx
import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from protocol import keys
from protocol.messages import PadInfo, parse
from protocol.trust import Role, open_envelope  # reachability here; the signatures have their own suite
from protocol.zenoh_acl import Member, access_control
from sim.testing.pad import start_sim_pad
from sim.testing.registry import TLAND, RouterProcess, start_registry
from tests.conftest import REPO, free_tcp_port

from .conftest import record, wait_for

EXAMPLES = REPO / "protocol" / "zenoh_examples"
PAD_EXAMPLE = REPO / "pad_service" / "examples" / "zenoh-mtls.json5"
FLEET = (("pad", "pad-01"), ("pad", "pad-02"), ("vehicle", "vehicle-01"), ("vehicle", "vehicle-02"),
         ("registry", "registry"))
FORGED = b"forged"
REAL = b"real"
ROUNDS = 10
QUERY_TIMEOUT_S = 1.0
SEEN_TIMEOUT_S = 5.0
SETTLE_S = 0.2
"""After the sentinel arrived: time for anything the attacker sent before it to arrive too."""


# -- certificates ---------------------------------------------------------------------------

def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def make_pki(d: Path, names: list[str]) -> None:
    """``ca.pem`` and, per name, ``NAME-key.pem`` / ``NAME-cert.pem`` (CN = NAME, SAN 127.0.0.1)."""
    now = datetime.datetime.now(datetime.timezone.utc)
    valid = dict(not_valid_before=now - datetime.timedelta(minutes=5), not_valid_after=now + datetime.timedelta(days=1))
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(_name("fleet-ca")).issuer_name(_name("fleet-ca"))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(valid["not_valid_before"]).not_valid_after(valid["not_valid_after"])
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .sign(ca_key, hashes.SHA256()))
    (d / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    for cn in names:
        k = ec.generate_private_key(ec.SECP256R1())
        c = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca.subject)
             .public_key(k.public_key()).serial_number(x509.random_serial_number())
             .not_valid_before(valid["not_valid_before"]).not_valid_after(valid["not_valid_after"])
             .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                         x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), critical=False)
             .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
             .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                            critical=False)
             .sign(ca_key, hashes.SHA256()))
        (d / f"{cn}-key.pem").write_bytes(k.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                                          serialization.NoEncryption()))
        (d / f"{cn}-cert.pem").write_bytes(c.public_bytes(serialization.Encoding.PEM))


def absolute_paths(text: str, d: Path, rename: dict[str, str] | None = None) -> str:
    """An example config's text with its relative ``*.pem`` paths made absolute in ``d``."""
    rename = rename or {}
    return re.sub(r'"([\w.-]+\.pem)"', lambda m: json.dumps(str(d / rename.get(m.group(1), m.group(1)))), text)


# -- the network ----------------------------------------------------------------------------

def client(d: Path, example: str, cn: str, endpoint: str) -> zenoh.Session:
    """A fleet member in client mode: the example client file, with ``cn``'s certificate."""
    cfg = zenoh.Config.from_json5(absolute_paths((EXAMPLES / example).read_text(), d,
                                                 {f"{example[:-len('.json5')]}-key.pem": f"{cn}-key.pem",
                                                  f"{example[:-len('.json5')]}-cert.pem": f"{cn}-cert.pem"}))
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return zenoh.open(cfg)


CLIENT_EXAMPLE = {"pad": "pad-01.json5", "vehicle": "vehicle-01.json5", "registry": "registry.json5"}


@dataclass
class Net:
    """Sessions by device id; the test's declarations go away with them."""

    s: dict[str, zenoh.Session]
    keep: list[object] = field(default_factory=list)
    reached: int | None = None
    """Queries that reached an attacker's queryable (set by :func:`forged_replies`)."""

    def __getitem__(self, name: str) -> zenoh.Session:
        return self.s[name]

    def hold(self, *decls: object) -> None:
        self.keep.extend(decls)

    def close(self) -> None:
        for d in self.keep:
            try:
                d.undeclare()  # type: ignore[attr-defined]
            except Exception:  # a declaration of a closed session
                pass
        for s in self.s.values():
            s.close()


@dataclass(frozen=True)
class Fabric:
    d: Path
    endpoint: str

    def net(self, names=tuple(n for _, n in FLEET)) -> Net:
        roles = dict((n, r) for r, n in FLEET)
        return Net({n: client(self.d, CLIENT_EXAMPLE[roles[n]], n, self.endpoint) for n in names})


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("zenoh-acl")
    make_pki(d, ["router", *(n for _, n in FLEET)])
    return d


def _router(d: Path, name: str, text: str) -> Iterator[Fabric]:
    cfg = d / f"{name}.json5"
    cfg.write_text(text)
    ep = f"tls/127.0.0.1:{free_tcp_port()}"
    proc = RouterProcess([TLAND, "registry", "router", "--listen", ep, "--zenoh-config", str(cfg), "--log-level", "warning"],
                         d / f"{name}.log", ep)
    try:
        yield Fabric(d, ep)
    finally:
        proc.stop()


@pytest.fixture(scope="module")
def acl_router(pki) -> Iterator[Fabric]:
    """The fleet's router exactly as in protocol/zenoh_examples/router.json5."""
    yield from _router(pki, "router-acl", absolute_paths((EXAMPLES / "router.json5").read_text(), pki))


@pytest.fixture(scope="module")
def open_router(pki) -> Iterator[Fabric]:
    """The same router with access control off (mTLS still on): every attack must get through."""
    text = absolute_paths((EXAMPLES / "router.json5").read_text(), pki)
    off = text.replace("  access_control: {\n    enabled: true,", "  access_control: {\n    enabled: false,", 1)
    assert off != text
    yield from _router(pki, "router-open", off)


# -- probes ---------------------------------------------------------------------------------

def gather(session: zenoh.Session, selector: str, payload: bytes | None = None) -> list[tuple[str, bytes]]:
    """Every reply to one query (no consolidation): ("ok"|"err", payload)."""
    out = []
    for r in session.get(selector, payload=payload, timeout=QUERY_TIMEOUT_S, consolidation=zenoh.ConsolidationMode.NONE):
        out.append(("ok", r.ok.payload.to_bytes()) if r.ok is not None else ("err", r.err.payload.to_bytes()))
    return out


def serve(net: Net, who: str, key: str, answer: bytes, hits: list[str] | None = None) -> None:
    """``who`` answers ``key`` (a key or a wildcard) with ``answer`` on the query's own key."""
    def on_query(q: zenoh.Query) -> None:
        if hits is not None:
            hits.append(str(q.key_expr))
        asked = str(q.key_expr)
        q.reply(asked if "*" not in asked else key.replace("*", P1), answer)
    net.hold(net[who].declare_queryable(key, on_query))


def tokens_seen(net: Net, observers: tuple[str, ...]) -> Callable[[], set[str]]:
    """Liveliness tokens under tland/pad/*/alive that the observers see (subscriber with history)."""
    seen: set[str] = set()
    for o in observers:
        net.hold(net[o].liveliness().declare_subscriber(
            keys.ALL_PADS_ALIVE, lambda s: seen.add(str(s.key_expr)) if s.kind == zenoh.SampleKind.PUT else None,
            history=True))

    def now() -> set[str]:
        for o in observers:
            seen.update(str(r.ok.key_expr) for r in net[o].liveliness().get(keys.ALL_PADS_ALIVE, timeout=QUERY_TIMEOUT_S)
                        if r.ok is not None)
        return set(seen)
    return now


def forged_tokens(net: Net, *, attacker: str, fakes: list[str], observers: tuple[str, ...], sentinel: str) -> tuple[int, int]:
    """``attacker`` declares liveliness tokens of pads it is not; the ``sentinel`` pad declares its
    own afterwards. Accepted: forged tokens an observer sees."""
    seen = tokens_seen(net, observers)
    net.hold(*(net[attacker].liveliness().declare_token(keys.pad_alive(p)) for p in fakes))
    net.hold(net[sentinel].liveliness().declare_token(keys.pad_alive(sentinel)))
    wait_for(lambda: keys.pad_alive(sentinel) in seen(), SEEN_TIMEOUT_S, f"{sentinel}'s own token at {observers}")
    time.sleep(SETTLE_S)
    got = seen()
    return len(fakes), sum(keys.pad_alive(p) in got for p in fakes)


def forged_replies(net: Net, *, attacker: str, served: list[str], queries: list[tuple[str, str]],
                   owner: str | None = None) -> tuple[int, int]:
    """``attacker`` declares queryables on keys it does not own and answers FORGED; ``owner`` (if
    any) answers the same keys REAL. Each (querier, selector) asks ROUNDS times. Accepted: queries
    that got a forged reply. With an owner, every query must also get its real reply."""
    hits: list[str] = []
    for k in served:
        serve(net, attacker, k, FORGED, hits)
        if owner is not None and "*" not in k:
            serve(net, owner, k, REAL)
    time.sleep(SETTLE_S)  # declarations reach the router before the first query
    attempts = accepted = 0
    for _ in range(ROUNDS):
        for querier, selector in queries:
            got = gather(net[querier], selector, b"{}")
            attempts += 1
            accepted += any(p == FORGED for _, p in got)
            if owner is not None:
                assert (("ok", REAL) in got), f"{querier} got no real reply on {selector}: {got}"
    net.reached = len(hits)
    return attempts, accepted


def forged_puts(net: Net, *, attacker: str, puts: list[str], subs: list[tuple[str, str]],
                sentinel: tuple[str, str]) -> tuple[int, int]:
    """``attacker`` puts FORGED on keys it may not write; each (observer, key expr) subscribes;
    the ``sentinel`` (who, key) then puts REAL through a declared publisher where every observer
    listens. Accepted: forged puts that reached an observer."""
    got: dict[str, list[bytes]] = {}
    for o, ke in subs:
        bucket = got.setdefault(f"{o} {ke}", [])
        net.hold(net[o].declare_subscriber(ke, lambda s, b=bucket: b.append(s.payload.to_bytes())))
    time.sleep(SETTLE_S)
    attempts = 0
    for i in range(ROUNDS):
        for k in puts:
            net[attacker].put(k, FORGED + b"-%d" % attempts)
            attempts += 1
    who, key = sentinel
    pub = net[who].declare_publisher(key)  # as the pad's status publisher (it sends only to known subscribers)
    net.hold(pub)
    for i in range(ROUNDS):
        pub.put(REAL)
    wait_for(lambda: all(REAL in b for b in got.values()), SEEN_TIMEOUT_S, f"{who}'s put on {key} at every observer")
    time.sleep(SETTLE_S)
    return attempts, len({p for b in got.values() for p in b if p.startswith(FORGED)})


P1, P2, P77 = "pad-01", "pad-02", "pad-77"

ATTACKS: dict[str, Callable[[Net], tuple[int, int]]] = {
    "zenoh acl: vehicle declares pads' liveliness tokens": partial(
        forged_tokens, attacker="vehicle-01", fakes=[P1, P77, "pad-78", "pad-79", "pad-80"], observers=("registry", "vehicle-02"), sentinel=P2),
    "zenoh acl: pad declares another pad's liveliness token": partial(
        forged_tokens, attacker=P2, fakes=[P1, "pad-81", "pad-82"], observers=("registry", "vehicle-01"), sentinel=P2),
    "zenoh acl: registry declares a pad's liveliness token": partial(
        forged_tokens, attacker="registry", fakes=[P1, "pad-83", "pad-84"], observers=("vehicle-01",), sentinel=P2),
    "zenoh acl: vehicle serves a pad's info/status/session": partial(
        forged_replies, attacker="vehicle-01", owner=P1,
        served=[keys.pad_info(P1), keys.pad_status(P1), keys.pad_session(P1)],
        queries=[("registry", keys.ALL_PADS_INFO), ("registry", keys.pad_status(P1)),
                 ("vehicle-02", keys.pad_info(P1)), ("vehicle-02", keys.pad_session(P1))]),
    "zenoh acl: vehicle serves the registry's answers": partial(
        forged_replies, attacker="vehicle-01", owner="registry", served=[keys.REGISTRY_PADS],
        queries=[("vehicle-02", keys.REGISTRY_PADS)]),
    "zenoh acl: pad serves another pad's info (key and wildcard)": partial(
        forged_replies, attacker=P2, owner=P1, served=[keys.pad_info(P1), keys.ALL_PADS_INFO],
        queries=[("registry", keys.ALL_PADS_INFO), ("vehicle-01", keys.pad_info(P1))]),
    "zenoh acl: registry serves a pad's info": partial(
        forged_replies, attacker="registry", owner=P1, served=[keys.pad_info(P1)],
        queries=[("vehicle-01", keys.pad_info(P1))]),
    "zenoh acl: vehicle puts a pad's status": partial(
        forged_puts, attacker="vehicle-01", puts=[keys.pad_status(P1)],
        subs=[("registry", keys.ALL_PADS_STATUS), ("vehicle-02", keys.pad_status(P1))], sentinel=(P1, keys.pad_status(P1))),
    "zenoh acl: pad puts another pad's status": partial(
        forged_puts, attacker=P2, puts=[keys.pad_status(P1)],
        subs=[("registry", keys.ALL_PADS_STATUS), ("vehicle-01", keys.pad_status(P1))], sentinel=(P1, keys.pad_status(P1))),
    "zenoh acl: pad puts into another pad's session": partial(
        forged_puts, attacker=P2, puts=[keys.pad_session_release(P1, "s1"), keys.pad_session_phase(P1, "s1")],
        subs=[(P1, keys.pad_session_all(P1))], sentinel=("vehicle-01", keys.pad_session_release(P1, "s1"))),
    "zenoh acl: registry puts a pad's status": partial(
        forged_puts, attacker="registry", puts=[keys.pad_status(P1)],
        subs=[("vehicle-01", keys.pad_status(P1))], sentinel=(P1, keys.pad_status(P1))),
}

OPEN_TALLY: dict[str, tuple[int, int]] = {}


@pytest.fixture
def acl_net(acl_router) -> Iterator[Net]:
    net = acl_router.net()
    try:
        yield net
    finally:
        net.close()


@pytest.fixture
def open_net(open_router) -> Iterator[Net]:
    net = open_router.net()
    try:
        yield net
    finally:
        net.close()


def _reached(net: Net) -> str:
    return "" if net.reached is None else f"; {net.reached} queries reached the attacker's queryables"


@pytest.mark.parametrize("attack", list(ATTACKS))
def test_the_router_drops_what_a_role_does_not_own(acl_net, attack):
    attempts, accepted = ATTACKS[attack](acl_net)
    record(attack, attempts, accepted)
    print(f"\n{attack}: {attempts} attempts, {accepted} accepted (access control on){_reached(acl_net)}")
    assert attempts > 0
    assert accepted == 0
    assert acl_net.reached in (None, 0), "a query reached a queryable its role may not declare"


@pytest.mark.parametrize("attack", list(ATTACKS))
def test_without_access_control_the_same_attack_gets_through(open_net, attack):
    attempts, accepted = ATTACKS[attack](open_net)
    OPEN_TALLY[attack] = (attempts, accepted)
    print(f"\n{attack}: {attempts} attempts, {accepted} accepted (access control OFF){_reached(open_net)}")
    assert accepted > 0, "the probe saw nothing even without access control: it proves nothing with it"


def test_each_role_still_does_its_job_through_the_router(acl_net):
    net = acl_net
    # pad-01: liveliness token, info / status / session queryables, status publisher, session subscriber
    hints: list[str] = []
    net.hold(net[P1].liveliness().declare_token(keys.pad_alive(P1)),
             net[P1].declare_subscriber(keys.pad_session_all(P1), lambda s: hints.append(str(s.key_expr))),
             net[P1].declare_queryable(keys.pad_session(P1), lambda q: q.reply_err(b"refused: not signed")))
    serve(net, P1, keys.pad_info(P1), REAL)
    serve(net, P1, keys.pad_status(P1), REAL)
    # the registry: its queryable; vehicles: status subscriber
    serve(net, "registry", keys.REGISTRY_PADS, REAL)
    status: list[bytes] = []
    net.hold(net["vehicle-01"].declare_subscriber(keys.pad_status(P1), lambda s: status.append(s.payload.to_bytes())))
    seen = tokens_seen(net, ("registry", "vehicle-01"))
    wait_for(lambda: keys.pad_alive(P1) in seen(), SEEN_TIMEOUT_S, "pad-01's token at the registry and the vehicle")

    assert gather(net["vehicle-01"], keys.ALL_PADS_INFO) == [("ok", REAL)]
    assert gather(net["registry"], keys.ALL_PADS_INFO) == [("ok", REAL)]
    assert gather(net["registry"], keys.pad_status(P1)) == [("ok", REAL)]
    assert gather(net["vehicle-01"], keys.pad_session(P1), b"{}") == [("err", b"refused: not signed")]
    assert gather(net["vehicle-01"], keys.REGISTRY_PADS) == [("ok", REAL)]
    pub = net[P1].declare_publisher(keys.pad_status(P1))
    net.hold(pub)
    pub.put(REAL)
    wait_for(lambda: status, SEEN_TIMEOUT_S, "pad-01's status at vehicle-01")
    net["vehicle-01"].put(keys.pad_session_phase(P1, "s1"), b"{}")
    net["vehicle-02"].put(keys.pad_session_release(P1, "s2"), b"{}")
    wait_for(lambda: len(hints) == 2, SEEN_TIMEOUT_S, "the vehicles' hint and release at pad-01")
    assert sorted(hints) == [keys.pad_session_phase(P1, "s1"), keys.pad_session_release(P1, "s2")]


def test_the_example_router_section_is_what_the_generator_builds():
    members = [Member(role=Role(r), device_id=n) for r, n in FLEET]
    shipped = zenoh.Config.from_file(str(EXAMPLES / "router.json5"))
    built = zenoh.Config()
    built.insert_json5("access_control", json.dumps(access_control(members)))
    assert json.loads(shipped.get_json("access_control")) == json.loads(built.get_json("access_control"))
    pad = zenoh.Config.from_file(str(PAD_EXAMPLE))
    visitors = [Member(role=Role.VEHICLE, device_id="vehicle-01"), Member(role=Role.REGISTRY, device_id="registry")]
    built.insert_json5("access_control", json.dumps(access_control(visitors, include_pads=False)))
    assert json.loads(pad.get_json("access_control")) == json.loads(built.get_json("access_control"))
    for f in ("pad-01.json5", "vehicle-01.json5", "registry.json5"):
        c = zenoh.Config.from_file(str(EXAMPLES / f))
        assert c.get_json("mode") == '"client"' and c.get_json("transport/link/tls/enable_mtls") == "true", f


def test_a_listening_pad_enforces_the_roles_itself(pki):
    """No router: pad-01 listens with pad_service/examples/zenoh-mtls.json5; the vehicle and the
    registry are its clients."""
    ep = f"tls/127.0.0.1:{free_tcp_port()}"
    cfg = zenoh.Config.from_json5(absolute_paths(PAD_EXAMPLE.read_text(), pki,
                                                 {"pad-key.pem": "pad-01-key.pem", "pad-cert.pem": "pad-01-cert.pem"}))
    cfg.insert_json5("listen/endpoints", json.dumps([ep]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    pad = zenoh.open(cfg)
    net = Net({P1: pad, **{n: client(pki, CLIENT_EXAMPLE[r], n, ep) for r, n in (("vehicle", "vehicle-01"),
                                                                                 ("registry", "registry"))}})
    try:
        runs = {
            "zenoh acl, listening pad: vehicle declares pads' liveliness tokens": partial(
                forged_tokens, attacker="vehicle-01", fakes=[P77, "pad-78", "pad-79"], observers=("registry",), sentinel=P1),
            "zenoh acl, listening pad: vehicle serves the pad's info": partial(
                forged_replies, attacker="vehicle-01", owner=P1, served=[keys.pad_info(P1), keys.ALL_PADS_INFO],
                queries=[("registry", keys.ALL_PADS_INFO), ("registry", keys.pad_info(P1))]),
            "zenoh acl, listening pad: vehicle puts the pad's status": partial(
                forged_puts, attacker="vehicle-01", puts=[keys.pad_status(P1)],
                subs=[("registry", keys.ALL_PADS_STATUS)], sentinel=(P1, keys.pad_status(P1))),
        }
        for name, run in runs.items():
            net.reached = None
            attempts, accepted = run(net)
            record(name, attempts, accepted)
            print(f"\n{name}: {attempts} attempts, {accepted} accepted{_reached(net)}")
            assert accepted == 0 and net.reached in (None, 0), name
    finally:
        net.close()


def test_a_real_pad_and_registry_work_through_the_router(acl_router, tmp_path):
    """``tland pad --sim`` as pad-01 and ``tland registry`` in client mode with their example
    files (protocol/zenoh_examples/): the vehicle gets the pad's signed info and status, the
    registry lists the pad, and the vehicle gets the registry's answer."""
    d = acl_router.d
    files = {}
    for who in ("pad-01", "registry"):
        files[who] = tmp_path / f"{who}.json5"
        files[who].write_text(absolute_paths((EXAMPLES / f"{who}.json5").read_text(), d))
    pad = start_sim_pad(tmp_path, pad_id=P1, time_scale=50.0, extra_args=[
        "--zenoh-mode", "client", "--zenoh-connect", acl_router.endpoint, "--zenoh-config", str(files["pad-01"]),
        "--firmware-port", "/dev/nonexistent"])  # no firmware link: the pad is STALE, which keeps it light
    reg = start_registry(tmp_path, mode="client", connect=[acl_router.endpoint],
                         extra_args=["--zenoh-config", str(files["registry"])])
    net = acl_router.net(("vehicle-01",))
    try:
        status: list[bytes] = []
        net.hold(net["vehicle-01"].declare_subscriber(keys.pad_status(P1), lambda s: status.append(s.payload.to_bytes())))
        info = [open_envelope(p).payload for ok, p in gather(net["vehicle-01"], keys.pad_info(P1)) if ok == "ok"]
        assert [parse(PadInfo, p).pad_id for p in info] == [P1]
        wait_for(lambda: status, SEEN_TIMEOUT_S, "the real pad's status at vehicle-01")
        env = open_envelope(status[0])
        assert (env.role, env.id, env.key) == (Role.PAD, P1, keys.pad_status(P1))
        wait_for(lambda: [p["pad_id"] for p in httpx.get(f"{reg.http_url}/api/pads", timeout=5).json()["pads"]] == [P1],
                 SEEN_TIMEOUT_S, "pad-01 in the registry")
        answers = [open_envelope(p) for ok, p in gather(net["vehicle-01"], keys.REGISTRY_PADS) if ok == "ok"]
        assert [(a.role, a.key) for a in answers] == [(Role.REGISTRY, keys.REGISTRY_PADS)]
    finally:
        net.close()
        reg.stop()
        pad.stop()


# -- the vehicle: tland onboard --zenoh-config ----------------------------------------------

def _onboard_zenoh(*argv: str):
    """What ``tland onboard ARGV`` opens its Zenoh session with: the arguments checked as the CLI
    checks them, then the mission's own opener (onboard.mission.app.open_zenoh)."""
    from onboard.cli import build_parser, config_from_args, validate_args
    from onboard.mission.app import open_zenoh

    a = build_parser().parse_args(["--mavlink", "udpin:127.0.0.1:0", "--vehicle-id", "vehicle-01", *argv])
    problems = [p for p in validate_args(a) if p.startswith("--zenoh")]
    assert not problems, problems
    return open_zenoh(config_from_args(a))


@pytest.fixture(scope="module")
def pad_behind_router(acl_router, tmp_path_factory):
    """``tland pad --sim`` as pad-01, a client of the fleet's router with pad-01.json5."""
    tmp = tmp_path_factory.mktemp("pad-behind-router")
    f = tmp / "pad-01.json5"
    f.write_text(absolute_paths((EXAMPLES / "pad-01.json5").read_text(), acl_router.d))
    pad = start_sim_pad(tmp, pad_id=P1, time_scale=50.0, extra_args=[
        "--zenoh-mode", "client", "--zenoh-connect", acl_router.endpoint, "--zenoh-config", str(f),
        "--firmware-port", "/dev/nonexistent"])
    try:
        yield pad
    finally:
        pad.stop()


def test_tland_onboard_reaches_a_pad_through_the_router_with_the_vehicle_example(acl_router, pad_behind_router, tmp_path):
    """The vehicle's side of ``tland onboard --zenoh-config vehicle-01.json5 --zenoh-connect
    ROUTER``: over mutual TLS and the router's access control it gets pad-01's signed info,
    a landing session the pad then reports as vehicle-01's, and releases it."""
    from onboard.pad import PadClient
    from protocol.messages import Intent

    f = tmp_path / "vehicle-01.json5"
    f.write_text(absolute_paths((EXAMPLES / "vehicle-01.json5").read_text(), acl_router.d))
    s = _onboard_zenoh("--zenoh-config", str(f), "--zenoh-connect", acl_router.endpoint)
    c = PadClient(s, pad_id=P1, vehicle_id="vehicle-01", credentials=pad_behind_router.vehicle("vehicle-01"))
    try:
        assert len(list(s.info.routers_zid())) == 1 and not list(s.info.peers_zid())  # a client of the router
        info = c.fetch_info()
        assert info.pad_id == P1 and len(info.blob_markers()) == 3
        c.start()
        grant = c.reserve(Intent.LANDING)
        assert grant.session_id and grant.lease_s > 0
        wait_for(lambda: (st := c.status()[0]) is not None and st.session is not None
                 and st.session.vehicle_id == "vehicle-01", SEEN_TIMEOUT_S, "pad-01's status naming vehicle-01's session")
        c.release()
        wait_for(lambda: c.status()[0].session is None, SEEN_TIMEOUT_S, "pad-01's status after the release")
        assert c.refusals.total == 0
    finally:
        c.close()
        s.close()


def test_a_vehicle_certificate_the_fleet_ca_did_not_sign_opens_no_session(acl_router, pad_behind_router, tmp_path):
    """The same vehicle-01.json5 with a key and certificate (CN vehicle-01) from another CA: the
    router refuses the link, so the vehicle has no session and nothing reaches pad-01."""
    from onboard.pad import PadLinkError

    rogue = tmp_path / "rogue-ca"
    rogue.mkdir()
    make_pki(rogue, ["vehicle-01"])
    f = tmp_path / "vehicle-01.json5"
    f.write_text(absolute_paths((EXAMPLES / "vehicle-01.json5").read_text(), acl_router.d, {
        "vehicle-01-key.pem": str(rogue / "vehicle-01-key.pem"), "vehicle-01-cert.pem": str(rogue / "vehicle-01-cert.pem")}))
    t0 = time.monotonic()
    with pytest.raises(PadLinkError, match=r"cannot open the zenoh session .*vehicle-01\.json5") as refused:
        _onboard_zenoh("--zenoh-config", str(f), "--zenoh-connect", acl_router.endpoint)
    record("zenoh mTLS: vehicle with a certificate from another CA opens a session", 1, 0)
    print(f"\nrogue vehicle refused in {time.monotonic() - t0:.1f} s: {refused.value}")
    # the fleet's own vehicle-01 still gets through at the same moment: the refusal is the certificate's
    good = tmp_path / "good.json5"
    good.write_text(absolute_paths((EXAMPLES / "vehicle-01.json5").read_text(), acl_router.d))
    s = _onboard_zenoh("--zenoh-config", str(good), "--zenoh-connect", acl_router.endpoint)
    try:
        assert [ok for ok, _ in gather(s, keys.pad_info(P1))] == ["ok"]
    finally:
        s.close()


def test_tland_onboard_names_the_zenoh_config_file_and_what_is_wrong(tmp_path):
    from onboard.cli import build_parser, validate_args

    def problems(*argv: str) -> list[str]:
        a = build_parser().parse_args(["--mavlink", "udpin:127.0.0.1:0", *argv])
        return [p for p in validate_args(a) if "zenoh" in p]

    assert problems("--zenoh-config", str(tmp_path / "nope.json5")) == [
        f"--zenoh-config: file {tmp_path / 'nope.json5'} does not exist"]
    broken = tmp_path / "broken.json5"
    broken.write_text('{ mode: "client", connect: { endpoints: [')
    [p] = problems("--zenoh-config", str(broken))
    assert p.startswith(f"--zenoh-config: {broken}: not a valid zenoh config")
    router_mode = tmp_path / "router.json5"
    router_mode.write_text('{ mode: "router" }')
    assert problems("--zenoh-config", str(router_mode)) == [
        f"--zenoh-config: {router_mode}: mode \"router\" is not one of a vehicle's (peer, client)"]
    no_certs = tmp_path / "vehicle-01.json5"
    no_certs.write_text((EXAMPLES / "vehicle-01.json5").read_text())  # relative paths, no ca.pem here
    [p] = problems("--zenoh-config", str(no_certs), "--zenoh-connect", "tls/127.0.0.1:7447")
    assert p.startswith(f"--zenoh-config: {no_certs}: transport/link/tls/root_ca_certificate 'ca.pem' does not exist")
    assert problems("--zenoh-config", str(no_certs), "--zenoh-connect", "127.0.0.1:7447") == [
        "--zenoh-connect '127.0.0.1:7447': a Zenoh endpoint is PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447"]
