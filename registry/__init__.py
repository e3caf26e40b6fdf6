"""Fleet landing-site registry: discovers pads over Zenoh, keeps their records and status
history, answers "which pads are ready near me" over Zenoh and HTTP. See registry/README.md."""

from registry.errors import RegistryConfigError, RegistryError, RegistryLinkError, StorageError
from registry.geo import great_circle_m
from registry.select import Candidate, is_ready, select_pads
from registry.service import Registry, RegistryConfig, RegistryStats
from registry.backends import open_store
from registry.store import RecordStore, SqliteStore
from registry.zenoh_config import ZenohSettings, open_session

__all__ = [
    "Candidate",
    "RecordStore",
    "Registry",
    "RegistryConfig",
    "RegistryConfigError",
    "RegistryError",
    "RegistryLinkError",
    "RegistryStats",
    "SqliteStore",
    "StorageError",
    "ZenohSettings",
    "great_circle_m",
    "is_ready",
    "open_session",
    "open_store",
    "select_pads",
]
