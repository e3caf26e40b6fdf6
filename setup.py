"""Native kernels of the onboard detector (C11, CPython's buffer protocol, no other headers).

Everything else is in pyproject.toml. The kernels are optional: when a machine has no C
compiler the install still succeeds and the detector runs its pure-Python path (the same
results, slower); ``python -m onboard.detect.native`` says which path is in use.
"""

from setuptools import Extension, setup

COMMON = dict(extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra"], optional=True)

setup(ext_modules=[
    Extension("onboard.detect._blobs", ["onboard/detect/_native/blobs.c"], **COMMON),
    Extension("onboard.detect._edges", ["onboard/detect/_native/edges.c"], **COMMON),
])
