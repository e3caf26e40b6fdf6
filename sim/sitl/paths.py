"""Where the SITL builds are, and whether a test may skip when they are not."""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
SITL_ENV = "TLAND_SITL_DIR"
ARDUCOPTER_ENV = "TLAND_ARDUCOPTER"
"""An arducopter SITL binary anywhere (its copter.parm beside it, else the one in the SITL folder)."""


class SitlMissing(RuntimeError):
    """A SITL build is not where it should be."""


def sitl_dir() -> Path:
    """``$TLAND_SITL_DIR``, else ``../shared/sitl`` beside the repository."""
    env = os.environ.get(SITL_ENV)
    return Path(env) if env else REPO_ROOT.parent / "shared" / "sitl"


def arducopter_binary() -> Path:
    env = os.environ.get(ARDUCOPTER_ENV)
    exe = Path(env) if env else sitl_dir() / "ardupilot" / "arducopter"
    if not exe.is_file() or not os.access(exe, os.X_OK):
        raise SitlMissing(f"no ArduCopter SITL at {exe} (set {SITL_ENV} to the folder holding ardupilot/ and px4/)")
    return exe


def arducopter_defaults() -> Path:
    env = os.environ.get(ARDUCOPTER_ENV)
    parm = Path(env).with_name("copter.parm") if env else sitl_dir() / "ardupilot" / "copter.parm"
    if env and not parm.is_file():
        parm = sitl_dir() / "ardupilot" / "copter.parm"
    if not parm.is_file():
        raise SitlMissing(f"no ArduCopter default parameters at {parm}")
    return parm


def px4_archive() -> Path:
    tar = sitl_dir() / "px4" / "px4-sitl-sih-1.15.4.tar.xz"
    if not tar.is_file():
        raise SitlMissing(f"no PX4 SITL archive at {tar} (set {SITL_ENV})")
    return tar


def in_ci() -> bool:
    """Under CI a missing SITL is a failure, not a skip."""
    return os.environ.get("CI", "").lower() == "true"
