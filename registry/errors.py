"""Errors of the registry package.

    RegistryError                 everything this package raises
    ├── RegistryConfigError       a bad command-line option or config value (names the option and why)
    ├── StorageError              the record store failed (SQLite error, unsupported DSN)
    │   └── StorageConflict       a transaction lost a deadlock with another replica's; safe to run again
    └── RegistryLinkError         Zenoh could not be opened or used (wraps zenoh.ZError)

Bad queries are not exceptions that escape: they become an ``ErrorReply`` (Zenoh ``reply_err``,
HTTP 400/404), built from :class:`protocol.errors.MessageValidationError`.
"""

from __future__ import annotations


class RegistryError(RuntimeError):
    """Base class of the registry's errors."""


class RegistryConfigError(RegistryError, ValueError):
    """A configuration value is wrong; the message names the option and the reason."""


class StorageError(RegistryError):
    """The record store failed or cannot be opened."""


class StorageConflict(StorageError):
    """PostgreSQL aborted the transaction to break a deadlock (or a serialization race) with
    another replica's. The store's writes are idempotent, so the caller runs them again."""


class RegistryLinkError(RegistryError):
    """Zenoh failed (open, declare, query)."""
