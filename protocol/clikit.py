"""The conventions every ``tland`` subcommand's command line follows (issue 17), in one place.

Every layer builds its parsers with this module (it is in ``protocol`` so that ``pad_service``,
``onboard``, ``registry``, ``sim`` and ``tland`` may all import it):

- help: :class:`HelpFormatter` shows each option's default after its help (unless the help says
  it already) and keeps descriptions and epilogs as written; every option has help with its unit.
- logging: :func:`add_logging` adds ``-v/--verbose``, ``-q/--quiet`` and ``--log-level`` and
  :func:`setup_logging` applies them, with one rule for every command: INFO by default,
  ``-v`` DEBUG, ``-q`` WARNING, ``--log-level LEVEL`` overrides both; logs go to stderr
  (:func:`remove_logging` takes that handler off again).
- ``--json``: :class:`JsonOutput` sends whatever the command prints to stderr while it runs, so
  stdout is exactly one JSON document (:func:`dumps`: non-finite numbers become ``null``).
- files: a command that writes files takes ``--out DIR`` (or ``--data-dir DIR``) defaulting to
  :func:`default_out` (``./out/<command>`` under the current directory, :data:`OUT_ROOT`) and
  says where on stderr before it starts (:func:`announce`).
- validation: the ``type=`` functions below (:func:`positive_float`, :func:`fraction`, ...)
  reject a bad value before anything starts, and argparse names the option (exit code 2).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

OUT_ROOT = Path("out")
"""Where commands write by default: ``./out/<command>/`` under the current directory."""

LOG_LEVELS = ("debug", "info", "warning", "error")
DEFAULT_LOG_LEVEL = "info"
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
DISTRIBUTION = "tland"


# -- version -----------------------------------------------------------------------------------

def version() -> str:
    """The installed distribution's version, else the one in the source tree's pyproject.toml."""
    from importlib import metadata

    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        pass
    import tomllib

    pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
    try:
        return str(tomllib.loads(pyproject.read_text())["project"]["version"])
    except (OSError, KeyError, ValueError):
        return "unknown"


# -- help --------------------------------------------------------------------------------------

class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Every option's default shown, unless its help already says it or there is none to show
    (no default, a flag); descriptions and epilogs as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "(default" in text or "%(default)" in text or action.default in (None, argparse.SUPPRESS) \
                or action.nargs == 0 or action.default == []:
            return text
        return super()._get_help_string(action)


_ROLE = re.compile(r":(?:mod|func|class|meth|attr|data|exc|obj):`~?([^`]+)`")


def plain(text: str | None) -> str | None:
    """Docstring text for a terminal: no ``double backticks`` nor :mod:`roles`."""
    if text is None:
        return None
    return _ROLE.sub(r"\1", text).replace("``", "")


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` with :class:`HelpFormatter` whose description and epilog are
    :func:`plain`; its subcommands' parsers (``add_subparsers().add_parser``) are the same."""

    def __init__(self, *args: Any, **kw: Any):
        kw.setdefault("formatter_class", HelpFormatter)
        for key in ("description", "epilog"):
            if kw.get(key):
                kw[key] = plain(kw[key])
        super().__init__(*args, **kw)


def parser(prog: str, description: str | None = None, **kw: Any) -> Parser:
    """The parser of a ``tland`` command: a :class:`Parser`."""
    return Parser(prog=prog, description=description, **kw)


# -- logging -----------------------------------------------------------------------------------

def add_logging(p: argparse.ArgumentParser) -> None:
    """``-v/--verbose``, ``-q/--quiet`` and ``--log-level`` (the rule is in the module docstring)."""
    g = p.add_argument_group("logging (to stderr)")
    x = g.add_mutually_exclusive_group()
    x.add_argument("-v", "--verbose", action="store_true", help="log DEBUG and above (default: INFO)")
    x.add_argument("-q", "--quiet", action="store_true", help="log WARNING and above only")
    g.add_argument("--log-level", choices=LOG_LEVELS, type=str.lower, default=None, metavar="LEVEL",
                   help=f"one of {', '.join(LOG_LEVELS)}; overrides -v and -q (default: {DEFAULT_LOG_LEVEL})")


def log_level(args: argparse.Namespace) -> int:
    if getattr(args, "log_level", None):
        return int(getattr(logging, args.log_level.upper()))
    if getattr(args, "verbose", False):
        return logging.DEBUG
    if getattr(args, "quiet", False):
        return logging.WARNING
    return int(getattr(logging, DEFAULT_LOG_LEVEL.upper()))


class _StderrHandler(logging.StreamHandler):
    """Writes to ``sys.stderr`` as it is when a record is emitted, not as it was when logging
    was set up: a command run in-process (tests) whose stderr was a capture since closed would
    otherwise leave every later record of every thread failing with "I/O operation on closed file"."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # type: ignore[override]
    def stream(self):  # noqa: D102
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:
        pass


def remove_logging() -> None:
    """Take :func:`setup_logging`'s handler off the root logger (other handlers stay)."""
    root = logging.getLogger()
    for h in list(root.handlers):
        if getattr(h, "tland_clikit", False):
            root.removeHandler(h)


def setup_logging(args: argparse.Namespace, *, noisy: tuple[str, ...] = ()) -> int:
    """Configure the root logger from :func:`add_logging`'s options; ``noisy`` libraries log
    WARNING and above unless DEBUG is asked for. Returns the level."""
    level = log_level(args)
    root = logging.getLogger()
    remove_logging()  # a second main() in one process (tests) replaces its own handler only
    handler = _StderrHandler()
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    handler.tland_clikit = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    root.setLevel(level)
    for name in noisy:
        logging.getLogger(name).setLevel(level if level <= logging.DEBUG else max(level, logging.WARNING))
    return level


# -- --json ------------------------------------------------------------------------------------

def finite(v: Any) -> Any:
    """``v`` with every NaN or infinity replaced by None (numpy scalars and arrays as Python)."""
    if hasattr(v, "tolist") and not isinstance(v, (str, bytes)):  # numpy arrays and scalars
        v = v.tolist()
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [finite(x) for x in v]
    return v


def dumps(obj: Any, *, default: Callable[[Any], Any] | None = None, indent: int | None = None) -> str:
    """Strict JSON: non-finite numbers are ``null`` (``default`` converts other objects first)."""
    if default is not None:
        obj = json.loads(json.dumps(obj, default=default))  # NaN passes through Python's json
    return json.dumps(finite(obj), allow_nan=False, indent=indent)


class JsonOutput:
    """``with JsonOutput(args.json) as out: ...; out.emit(obj)``: while enabled, what the command
    prints (and what child processes write to file descriptor 1) goes to stderr, and
    :meth:`emit` writes the one JSON document to the real stdout. Disabled, it changes nothing
    and :meth:`emit` is a no-op."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self._stdout: TextIO | None = None
        self._saved_fd: int | None = None
        self._doc: str | None = None

    def __enter__(self) -> JsonOutput:
        if self.enabled:
            sys.stdout.flush()
            self._stdout = sys.stdout
            try:
                fd = sys.stdout.fileno()
                self._saved_fd = os.dup(fd)
                os.dup2(sys.stderr.fileno(), fd)
            except (AttributeError, OSError, ValueError):  # an in-memory stdout (a test's)
                self._saved_fd = None
            sys.stdout = sys.stderr
        return self

    def emit(self, obj: Any, *, default: Callable[[Any], Any] | None = None) -> None:
        if self.enabled:
            self._doc = dumps(obj, default=default)

    def __exit__(self, *exc: object) -> None:
        if not self.enabled or self._stdout is None:
            return
        sys.stderr.flush()
        sys.stdout = self._stdout
        if self._saved_fd is not None:
            os.dup2(self._saved_fd, self._stdout.fileno())
            os.close(self._saved_fd)
            self._saved_fd = None
        if self._doc is not None:
            self._stdout.write(self._doc + "\n")
            self._stdout.flush()


def add_json(p: argparse.ArgumentParser, what: str = "the results") -> None:
    p.add_argument("--json", action="store_true",
                   help=f"print {what} as one JSON document on stdout (the human-readable text goes to stderr)")


# -- output locations --------------------------------------------------------------------------

def default_out(*parts: str) -> Path:
    """``./out/PART/...``: the default directory of a command that writes files."""
    return OUT_ROOT.joinpath(*parts)


def announce(prog: str, what: str, path: Path | str) -> None:
    """Say on stderr, before starting, where a command writes (an absolute path)."""
    print(f"{prog}: {what} in {Path(path).resolve()}", file=sys.stderr, flush=True)


# -- argument types ----------------------------------------------------------------------------

def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def finite_float(text: str) -> float:
    return _float(text)


def positive_float(text: str) -> float:
    v = _float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def nonneg_float(text: str) -> float:
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def positive_int(text: str) -> int:
    v = _int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return v


def nonneg_int(text: str) -> int:
    v = _int(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def fraction(text: str) -> float:
    return float_in(0.0, 1.0)(text)


def float_in(lo: float, hi: float) -> Callable[[str], float]:
    """A ``type=`` for a number within ``lo..hi`` (both included)."""
    def parse(text: str) -> float:
        v = _float(text)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be within {lo:g}..{hi:g}, got {text}")
        return v
    parse.__name__ = f"number in {lo:g}..{hi:g}"
    return parse


def float_pair(text: str) -> tuple[float, float]:
    """``A,B``: two finite numbers."""
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected two numbers A,B, got {text!r}")
    return _float(parts[0]), _float(parts[1])


def float_list(text: str) -> tuple[float, ...]:
    """``A,B,...``: one or more finite numbers."""
    return tuple(_float(x) for x in text.split(","))
