"""Which pads answer a :class:`~protocol.messages.RegistryQuery`, in which order (pure functions).

A pad is *ready* for the registry when all of these hold:

1. it is online (its liveliness token ``tland/pad/{id}/alive`` exists),
2. its last status says READY,
3. that status is fresh: received no more than ``max_status_age_s`` ago by the registry's own
   clock (the pad's ``stamp_s`` is not compared with ours, the clocks are not shared).

With ``near=LAT,LON`` every answer carries ``distance_m`` (great circle, :mod:`registry.geo`),
``radius_m`` drops the pads farther away, and the pads come nearest first (ties by pad id);
without ``near`` they come by pad id. ``limit`` cuts the sorted list.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

from protocol.messages import RegistryPadRecord, RegistryQuery
from registry.geo import great_circle_m

DEFAULT_MAX_STATUS_AGE_S = 5.0


class Candidate(NamedTuple):
    record: RegistryPadRecord
    status_age_s: float | None
    """Seconds since the registry received the record's last status (None: never)."""


def is_ready(c: Candidate, max_status_age_s: float = DEFAULT_MAX_STATUS_AGE_S) -> bool:
    st = c.record.last_status
    return (
        c.record.online
        and st is not None
        and st.ready
        and c.status_age_s is not None
        and c.status_age_s <= max_status_age_s
    )


def select_pads(
    candidates: Iterable[Candidate],
    query: RegistryQuery,
    *,
    max_status_age_s: float = DEFAULT_MAX_STATUS_AGE_S,
) -> list[RegistryPadRecord]:
    """The records answering ``query``, filtered, sorted and limited (see the module docstring)."""
    near = query.near_lat_deg is not None and query.near_lon_deg is not None
    picked: list[tuple[float, str, RegistryPadRecord]] = []
    for c in candidates:
        rec = c.record
        if query.online_only and not rec.online:
            continue
        if query.ready_only and not is_ready(c, max_status_age_s):
            continue
        if near:
            d = great_circle_m(query.near_lat_deg, query.near_lon_deg, rec.info.site.lat_deg, rec.info.site.lon_deg)  # type: ignore[arg-type]
            if query.radius_m is not None and d > query.radius_m:
                continue
            picked.append((d, rec.pad_id, rec.model_copy(update={"distance_m": d})))
        else:
            picked.append((0.0, rec.pad_id, rec.model_copy(update={"distance_m": None})))
    picked.sort(key=lambda t: (t[0], t[1]))
    return [rec for _, _, rec in picked[: query.limit]]
