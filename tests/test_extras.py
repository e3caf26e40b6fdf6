"""The extras in pyproject.toml say what each machine needs: every third-party module a package
imports (read with ast, tland.layout) comes from a distribution in the base dependencies plus that
package's extra, so `pip install tland[pad]` is enough to run the pad service, and so on."""

from __future__ import annotations

import importlib.metadata
import re
import sys
import tomllib

import pytest

from tland import layout

# package -> the extra its machine installs (None: the base dependencies alone)
EXTRA_OF = {"protocol": None, "pad_service": "pad", "onboard": "onboard", "registry": "fleet", "sim": "sim",
            "tland": None}
# a product's extra must not bring the heavy pieces of another machine
NOT_IN = {"pad": {"opencv-python-headless", "pymavlink", "matplotlib"},
          "onboard": {"fastapi", "uvicorn", "pymodbus", "smbus2", "matplotlib"},
          "fleet": {"opencv-python-headless", "pymavlink", "pymodbus", "smbus2", "matplotlib"}}

PROJECT = tomllib.loads((layout.REPO / "pyproject.toml").read_text())["project"]
REQ = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?")


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _dists(requirements: list[str], seen: frozenset[str] = frozenset()) -> set[str]:
    """Distribution names of requirements, self-references (``tland[pad,onboard]``) expanded."""
    out: set[str] = set()
    for req in requirements:
        m = REQ.match(req)
        assert m, f"pyproject.toml: cannot read requirement {req!r}"
        name, extras = _norm(m.group(1)), [e.strip() for e in (m.group(2) or "").split(",") if e.strip()]
        if name == _norm(PROJECT["name"]):
            for e in extras:
                assert e in PROJECT["optional-dependencies"], f"pyproject.toml: {req!r} names no extra {e!r}"
                if e not in seen:
                    out |= _dists(PROJECT["optional-dependencies"][e], seen | {e})
        else:
            out.add(name)
    return out


def allowed(extra: str | None) -> set[str]:
    base = _dists(PROJECT["dependencies"])
    return base if extra is None else base | _dists(PROJECT["optional-dependencies"][extra])


def third_party(package: str) -> dict[str, list[str]]:
    """Top-level third-party module -> the file:line of each import of it in ``package``."""
    out: dict[str, list[str]] = {}
    for imp in layout.scan(packages=[package]):
        top = imp.target_top
        if top in layout.PACKAGES or top in sys.stdlib_module_names or top == "__future__" or top.startswith("_"):
            continue
        out.setdefault(top, []).append(imp.where())
    return out


@pytest.mark.parametrize("package", list(EXTRA_OF))
def test_every_third_party_import_is_in_the_extra_of_its_package(package):
    extra = EXTRA_OF[package]
    have = allowed(extra)
    provided = importlib.metadata.packages_distributions()
    missing = []
    for module, where in sorted(third_party(package).items()):
        dists = {_norm(d) for d in provided.get(module, [])}
        assert dists, f"{module} (imported at {where[0]}) is not installed: which distribution provides it?"
        if not dists & have:
            missing.append(f"{module} ({' or '.join(sorted(dists))}), imported at {', '.join(where[:3])}")
    what = f"[{extra}]" if extra else "the base dependencies"
    assert not missing, f"{package} imports modules that {what} does not install:\n  " + "\n  ".join(missing)


@pytest.mark.parametrize("extra", sorted(NOT_IN))
def test_a_machine_does_not_install_another_machines_stack(extra):
    assert not allowed(extra) & NOT_IN[extra]


def test_the_contract_alone_needs_only_pydantic_and_cryptography():
    # cryptography: Ed25519 device keys and signed messages (protocol.trust), needed on every machine
    assert _dists(PROJECT["dependencies"]) == {"pydantic", "cryptography"}


def test_dev_installs_the_simulator_and_the_test_tools():
    dev = allowed("dev")
    assert allowed("sim") <= dev
    assert {"pytest", "pytest-timeout", "hypothesis", "playwright"} <= dev
