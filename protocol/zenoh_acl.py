"""Role-scoped Zenoh access control (eclipse-zenoh 1.x ``access_control``), built from the fleet's
list of devices so nobody writes per-id rules by hand.

Defence in depth under the signatures of :mod:`protocol.trust`: a certificate of the fleet CA
gets a Zenoh link, and its common name decides what that link may carry. The node that loads the
section enforces it on each of its links, for the remote end of that link:

* ``ingress`` = what the remote device may send into this node (declare, put, query, reply),
* ``egress``  = what this node forwards to that device.

The fleet's router (``protocol/zenoh_examples/router.json5``) loads it for every role; pads,
vehicles and the registry connect to it in client mode. A field pad that listens itself (peer, no router) loads it
with ``include_pads=False`` (``pad_service/examples/zenoh-mtls.json5``): it is then the only node that
checks its visitors, and they must be clients of it (peers would link to each other past it).

What each role may send (ingress), by key (see :mod:`protocol.keys`):

    pad P       put, reply, declare_queryable, liveliness_token         tland/pad/P/**
                declare_subscriber                                      tland/pad/P/session/**
    vehicle V   query                                   tland/pad/** , tland/registry/**
                put                                     tland/pad/*/session/*/** , tland/vehicle/V/**
                declare_subscriber                      tland/pad/*/status
                liveliness_query, declare_liveliness_subscriber   tland/pad/*/alive
    registry    declare_subscriber                      tland/pad/*/status
                query                                   tland/pad/*/info , tland/pad/*/status
                liveliness_query, declare_liveliness_subscriber   tland/pad/*/alive
                declare_queryable, reply                tland/registry/**

and what it is sent (egress) is what those let the others send it: a pad gets queries and its
sessions' puts, a vehicle and the registry get replies, status puts and liveliness tokens (the
replies of a liveliness query are ``liveliness_token`` messages). Of the declarations, a pad needs
the status subscribers' (a client's declared publisher sends only when it knows of one); the
others need none. Zenoh matches a rule only when the rule's key expression *includes* the message's
(a wildcard query ``tland/pad/*/info`` is not included in ``tland/pad/P/**``), so the egress rules
that carry other devices' wildcards are written with wildcards too; for the same reason a pad's
wildcard queryable (``tland/pad/*/info``) is refused, not just narrowed.

Not expressible: which vehicle holds a session (``tland/pad/*/session/{sid}/**`` is open to every
vehicle; the pad takes hints and releases only from the key holding the session), the content of
a message (that is the signatures' job), and that a device uses client mode (a peer with a fleet
certificate is let in the same way). ``tland/vehicle/V/**`` is accepted from V but no role here
receives it (a dashboard role would).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from protocol import keys
from protocol.trust import Role

INGRESS = "ingress"
EGRESS = "egress"
ROLES = (Role.PAD, Role.VEHICLE, Role.REGISTRY)

_ALL_PADS = f"{keys.ROOT}/pad/**"
_PAD_SESSION_PUTS = f"{keys.ROOT}/pad/*/session/*/**"


@dataclass(frozen=True, kw_only=True)
class Member:
    """One device of the fleet as its Zenoh certificate names it."""

    role: Role
    device_id: str
    common_name: str = ""
    """The CN of its TLS certificate; empty = the device id."""

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {', '.join(r.value for r in ROLES)}, got {self.role!r}")
        keys.validate_id(self.device_id, f"{self.role.value} id")
        if not self.common_name:
            object.__setattr__(self, "common_name", self.device_id)

    @property
    def label(self) -> str:
        return f"{self.role.value}:{self.device_id}"


def _rule(rid: str, flow: str, messages: Sequence[str], key_exprs: Sequence[str]) -> dict:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": list(messages), "key_exprs": list(key_exprs)}


def member_rules(m: Member) -> list[dict]:
    """The allow rules of one device (ids prefixed with its label)."""
    p = m.label
    if m.role is Role.PAD:
        own = f"{keys.pad_prefix(m.device_id)}/**"
        return [
            _rule(f"{p}/in", INGRESS, ["put", "reply", "declare_queryable", "liveliness_token"], [own]),
            _rule(f"{p}/in-sub", INGRESS, ["declare_subscriber"], [f"{keys.pad_session(m.device_id)}/**"]),
            # Queries reach the pad with the querier's key (often tland/pad/*/info), hints and
            # releases with the vehicle's concrete key. The status subscribers' declarations
            # (tland/pad/*/status from the registry) tell the pad's declared publisher that
            # someone listens: without them a client's publisher sends nothing.
            _rule(f"{p}/out-query", EGRESS, ["query"], [_ALL_PADS]),
            _rule(f"{p}/out-put", EGRESS, ["put"], [f"{keys.pad_session(m.device_id)}/**"]),
            _rule(f"{p}/out-decl", EGRESS, ["declare_subscriber"], [keys.ALL_PADS_STATUS]),
        ]
    if m.role is Role.VEHICLE:
        own = f"{keys.ROOT}/vehicle/{m.device_id}/**"
        return [
            _rule(f"{p}/in-query", INGRESS, ["query"], [_ALL_PADS, keys.REGISTRY_ALL]),
            _rule(f"{p}/in-put", INGRESS, ["put"], [_PAD_SESSION_PUTS, own]),
            _rule(f"{p}/in-sub", INGRESS, ["declare_subscriber"], [keys.ALL_PADS_STATUS]),
            _rule(f"{p}/in-alive", INGRESS, ["liveliness_query", "declare_liveliness_subscriber"], [keys.ALL_PADS_ALIVE]),
            _rule(f"{p}/out-reply", EGRESS, ["reply"], [_ALL_PADS, keys.REGISTRY_ALL]),
            _rule(f"{p}/out-put", EGRESS, ["put"], [keys.ALL_PADS_STATUS]),
            _rule(f"{p}/out-alive", EGRESS, ["liveliness_token"], [keys.ALL_PADS_ALIVE]),
        ]
    return [
        _rule(f"{p}/in-sub", INGRESS, ["declare_subscriber"], [keys.ALL_PADS_STATUS]),
        _rule(f"{p}/in-query", INGRESS, ["query"], [keys.ALL_PADS_INFO, keys.ALL_PADS_STATUS]),
        _rule(f"{p}/in-alive", INGRESS, ["liveliness_query", "declare_liveliness_subscriber"], [keys.ALL_PADS_ALIVE]),
        _rule(f"{p}/in-serve", INGRESS, ["declare_queryable", "reply"], [keys.REGISTRY_ALL]),
        _rule(f"{p}/out-reply", EGRESS, ["reply"], [_ALL_PADS]),
        _rule(f"{p}/out-put", EGRESS, ["put"], [keys.ALL_PADS_STATUS]),
        _rule(f"{p}/out-alive", EGRESS, ["liveliness_token"], [keys.ALL_PADS_ALIVE]),
        _rule(f"{p}/out-query", EGRESS, ["query"], [keys.REGISTRY_ALL]),
    ]


def access_control(members: Iterable[Member], *, include_pads: bool = True) -> dict:
    """The ``access_control`` section for a node that enforces the rules of ``members``
    (``default_permission: deny``). ``include_pads=False`` leaves the pads out (a pad enforcing
    on its own links). Refuses two devices with the same certificate common name."""
    rules: list[dict] = []
    subjects: list[dict] = []
    policies: list[dict] = []
    seen: dict[str, str] = {}
    for m in members:
        if m.common_name in seen:
            raise ValueError(f"certificate common name {m.common_name!r} is used by {seen[m.common_name]} and {m.label}")
        seen[m.common_name] = m.label
        if m.role is Role.PAD and not include_pads:
            continue
        rs = member_rules(m)
        rules.extend(rs)
        subjects.append({"id": m.label, "cert_common_names": [m.common_name]})
        policies.append({"rules": [r["id"] for r in rs], "subjects": [m.label]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def to_json5(section: dict, indent: str = "") -> str:
    """``section`` as JSON5 text, one rule, subject or policy a line (JSON is valid JSON5);
    ``indent`` prefixes every line after the first (to nest it in a config file)."""
    lines = ["{"]
    for name, value in section.items():
        if isinstance(value, list):
            lines.append(f"  {name}: [")
            lines.extend(f"    {json.dumps(item)}," for item in value)
            lines.append("  ],")
        else:
            lines.append(f"  {name}: {json.dumps(value)},")
    lines.append("}")
    return ("\n" + indent).join(lines)


def _members(a) -> list[Member]:
    out = []
    for role, values in ((Role.PAD, a.pad), (Role.VEHICLE, a.vehicle), (Role.REGISTRY, a.registry)):
        for v in values:
            dev, _, cn = v.partition("=")
            out.append(Member(role=role, device_id=dev, common_name=cn))
    return out


def _cli(a) -> int:
    members = _members(a)
    if not members:
        raise ValueError("name at least one device (--pad, --vehicle, --registry)")
    print("access_control: " + to_json5(access_control(members, include_pads=not a.no_pads)) + ",")
    return 0


def add_parser(sub) -> None:
    """``tland keys zenoh-acl``: registered by :mod:`protocol.keys_cli`."""
    z = sub.add_parser(
        "zenoh-acl", help="print the role-scoped zenoh access_control section for a fleet's devices",
        description="Print the access_control section (JSON5) of the node that enforces it: the fleet's "
                    "router for every role, or with --no-pads a pad that listens itself. Paste it into "
                    "protocol/zenoh_examples/router.json5 (or the pad's file). Each device is ID or ID=CN "
                    "when its TLS certificate's common name is not its id.")
    z.add_argument("--pad", action="append", default=[], metavar="ID[=CN]", help="a pad (repeat)")
    z.add_argument("--vehicle", action="append", default=[], metavar="ID[=CN]", help="a vehicle (repeat)")
    z.add_argument("--registry", action="append", default=[], metavar="ID[=CN]", help="a registry (repeat)")
    z.add_argument("--no-pads", action="store_true", help="leave the pads' rules out (the enforcing node is a pad)")
    z.set_defaults(fn=_cli)
