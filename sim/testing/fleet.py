"""Throw-away fleets for simulation and tests (:class:`protocol.trust.Fleet`), one object per
directory per process, so a vehicle id has one signer (one boot epoch) however many pads a test
starts::

    fleet = make_fleet(tmp_path / "fleet", pads=["pad-01"], vehicles=["uav-01"])
    fleet.args("pad-01")                  # --key ... --trust ... for tland pad
    fleet.vehicle("uav-01")               # Credentials for a PadClient
"""

from __future__ import annotations

from pathlib import Path

from protocol.trust import Fleet, Role

DEFAULT_FLEET_ID = "sim-fleet"
_OPEN: dict[Path, Fleet] = {}


def fleet_at(directory: Path | str, fleet_id: str = DEFAULT_FLEET_ID) -> Fleet:
    """The fleet in ``directory`` (created if new)."""
    d = Path(directory).resolve()
    f = _OPEN.get(d)
    if f is None or not f.root_path.exists():
        f = _OPEN[d] = Fleet(d, fleet_id)
    return f


def make_fleet(directory: Path | str, *, pads: list[str] | tuple[str, ...] = (), vehicles: list[str] | tuple[str, ...] = (),
               registries: list[str] | tuple[str, ...] = (), fleet_id: str = DEFAULT_FLEET_ID) -> Fleet:
    f = fleet_at(directory, fleet_id)
    for role, ids in ((Role.PAD, pads), (Role.VEHICLE, vehicles), (Role.REGISTRY, registries)):
        for i in ids:
            f.key(i, role)
    return f


__all__ = ["Fleet", "fleet_at", "make_fleet"]
