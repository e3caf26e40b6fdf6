"""tland: thermal precision takeoff and landing. The `tland` command lives in :mod:`tland.cli`."""


def __getattr__(name: str) -> str:
    # The version is pyproject.toml's, read from the installed metadata (protocol.clikit.version);
    # looked up only when asked, so `python -m tland.layout` still needs nothing outside the standard library.
    if name == "__version__":
        from protocol.clikit import version

        return version()
    raise AttributeError(f"module 'tland' has no attribute {name!r}")
