"""Which native kernels of the detector are built (onboard/detect/_native, compiled by setup.py).

Each kernel is an optional CPython extension: a machine without a C compiler at install time runs
the pure-Python path of the same stage, with the same results, slower.

* ``blobs``: ``onboard.detect._blobs``, stage 4 of the detector (connected components);
* ``edges``: ``onboard.detect._edges``, :func:`onboard.detect.aruco.refine_corners_by_edges`.

``python -m onboard.detect.native`` prints which are in use and the file each is loaded from.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

KERNELS = ("blobs", "edges")


def _load(name: str) -> tuple[ModuleType | None, str]:
    try:
        return importlib.import_module(f"onboard.detect._{name}"), ""
    except ImportError as exc:
        return None, str(exc)


def available() -> dict[str, bool]:
    """{kernel name: built and importable} for every kernel in :data:`KERNELS`."""
    return {name: _load(name)[0] is not None for name in KERNELS}


def main(argv: list[str] | None = None) -> int:
    del argv
    for name in KERNELS:
        mod, why = _load(name)
        if mod is not None:
            print(f"{name}: native, {getattr(mod, '__file__', '?')}")
        else:
            print(f"{name}: pure Python ({why}; `pip install -e .` with a C compiler builds it)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
