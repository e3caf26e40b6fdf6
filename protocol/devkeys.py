"""Development keys, for simulation only (``tland pad --sim``, ``tland onboard --dev-fleet-key``,
the demo and the tests). Never on a field pad or a flying vehicle.

The fleet key lives here, in the contract, because both ends of a session (the pad that verifies
and the vehicle that signs) must agree on it without importing each other. It goes away when
every device signs with its own key (see the trust section of the design).
"""

from __future__ import annotations

DEV_FLEET_KEY = b"tland-dev-fleet-key-NOT-FOR-FIELD-USE"
