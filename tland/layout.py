"""The package layers and who imports whom: ``make check-layout`` (``python -m tland.layout``).

Layers point one way (see DESIGN.md, "Layout")::

    protocol  <-  pad_service, onboard, registry  <-  sim  <-  tland
    (contract)    (production: each imports only      (world, stand-ins,   (the CLI
                   protocol and itself)                harness, benches)    dispatcher)

A module may import its own package and packages on a lower layer, never a sibling on its own
layer nor anything above. Inside ``sim`` the experiments, benchmarks and the demo are the top:
the rest of ``sim`` does not import them. Test helpers live in ``sim.testing``, which production
code (layers 0 and 1) can therefore never import; a ``testing`` module of their own is refused too.
The parts of one package (``onboard.detect``, ``onboard.estimate``, ...) import each other one way:
an import cycle between them is a violation as well.

Imports are read with :mod:`ast`, not by importing: ``import x`` and ``from x import y`` at any
depth (module level, in functions, under ``if TYPE_CHECKING``), relative imports resolved, and
``importlib.import_module("x")`` with a literal name. Only the standard library is used here, so
this runs before anything is installed.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

# package -> layer; a package may import only itself and lower layers
LAYERS: dict[str, int] = {"protocol": 0, "pad_service": 1, "onboard": 1, "registry": 1, "sim": 2, "tland": 3}
PACKAGES: tuple[str, ...] = tuple(LAYERS)
PRODUCTS: tuple[str, ...] = ("pad_service", "onboard", "registry")
# the top of sim: nothing else in sim imports them
SIM_TOP: tuple[str, ...] = ("sim.bench", "sim.experiments", "sim.demo")


@dataclass(frozen=True)
class Import:
    """One imported module name as written in one file."""

    path: Path          # relative to the root
    line: int
    importer: str       # dotted module name of the file
    target: str         # dotted module name imported (``from a import b``: ``a.b`` if that is a module)

    @property
    def package(self) -> str:
        return self.importer.split(".")[0]

    @property
    def target_top(self) -> str:
        return self.target.split(".")[0]

    def where(self) -> str:
        return f"{self.path}:{self.line}"


def module_name(path: Path, root: Path = REPO) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_module(dotted: str, root: Path) -> bool:
    p = root.joinpath(*dotted.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def _resolve_relative(importer: str, is_package: bool, level: int, module: str | None) -> str:
    base = importer.split(".") if is_package else importer.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join([*base, *([module] if module else [])])


def file_imports(path: Path, root: Path = REPO) -> list[Import]:
    """Every module name ``path`` imports, in order of appearance."""
    rel = path.relative_to(root)
    importer = module_name(path, root)
    is_package = path.name == "__init__.py"
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(rel))
    out: list[Import] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [Import(rel, node.lineno, importer, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = _resolve_relative(importer, is_package, node.level, node.module)
            targets: dict[str, None] = {}  # one entry per module named, in order
            for alias in node.names:
                sub = f"{base}.{alias.name}" if base else alias.name
                targets[sub if alias.name != "*" and _is_module(sub, root) else base] = None
            out += [Import(rel, node.lineno, importer, t) for t in targets]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in ("import_module", "__import__"):
                out.append(Import(rel, node.lineno, importer, node.args[0].value))
    return sorted(out, key=lambda i: i.line)


def package_files(package: str, root: Path = REPO) -> list[Path]:
    return sorted(p for p in (root / package).rglob("*.py") if "__pycache__" not in p.parts)


def scan(root: Path = REPO, packages: Iterable[str] = PACKAGES) -> list[Import]:
    """The imports of every production file (the packages' ``.py`` files; not tests)."""
    return [imp for pkg in packages for path in package_files(pkg, root) for imp in file_imports(path, root)]


def _in(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def violation(imp: Import) -> str | None:
    """Why this import breaks the layers, or None."""
    src, dst = imp.package, imp.target_top
    if LAYERS.get(src, 99) <= 1 and "testing" in imp.target.split(".")[1:]:
        return f"{imp.importer} imports {imp.target}: test helpers are not production code (they live in sim.testing)"
    if dst not in LAYERS or dst == src:
        if src == "sim" and not any(_in(imp.importer, t) for t in SIM_TOP):
            top = next((t for t in SIM_TOP if _in(imp.target, t)), None)
            if top:
                return f"{imp.importer} imports {imp.target}: {top} is the top of sim (only tland and the rest of the top may)"
        return None
    if LAYERS[dst] == LAYERS[src]:
        return f"{imp.importer} imports {imp.target}: {src} and {dst} are siblings on layer {LAYERS[src]}"
    if LAYERS[dst] > LAYERS[src]:
        return f"{imp.importer} imports {imp.target}: {dst} (layer {LAYERS[dst]}) is above {src} (layer {LAYERS[src]})"
    return None


def violations(imports: Iterable[Import]) -> list[str]:
    return [f"{imp.where()}: {why}" for imp in imports if (why := violation(imp))]


def _part(module: str) -> str:
    return ".".join(module.split(".")[:2])


def cycles(imports: Iterable[Import]) -> list[str]:
    """Import cycles between the parts of one package (``onboard.detect`` <-> ``onboard.estimate``),
    each as ``a -> b -> a`` with the file:line of every step."""
    first: dict[tuple[str, str], Import] = {}
    for i in imports:
        a, b = _part(i.importer), _part(i.target)
        if i.target_top == i.package and a != b and i.package not in (a, b):
            first.setdefault((a, b), i)
    graph: dict[str, list[str]] = {}
    for a, b in first:
        graph.setdefault(a, []).append(b)
    out: list[str] = []
    seen: set[frozenset[str]] = set()

    def walk(node: str, path: list[str]) -> None:
        for nxt in graph.get(node, ()):
            if nxt == path[0]:
                ring = frozenset(path)
                if ring not in seen:
                    seen.add(ring)
                    steps = [first[(x, y)].where() for x, y in zip(path, [*path[1:], path[0]])]
                    out.append(" -> ".join([*path, path[0]]) + f" ({', '.join(steps)})")
            elif nxt not in path and nxt > path[0]:  # each cycle once, from its smallest part
                walk(nxt, [*path, nxt])

    for start in sorted(graph):
        walk(start, [start])
    return out


def edges(imports: Iterable[Import]) -> Counter[tuple[str, str]]:
    """(importer package, imported package) -> number of import statements (other packages only)."""
    return Counter((i.package, i.target_top) for i in imports if i.target_top in LAYERS and i.target_top != i.package)


def table(imports: Sequence[Import]) -> str:
    """Who imports whom: a row per importing package, a column per imported one, import counts."""
    e = edges(imports)
    width = max(len(p) for p in PACKAGES) + 2
    head = "importer \\ imported".ljust(width + 8) + "".join(p.rjust(width) for p in PACKAGES)
    lines = [head, "-" * len(head)]
    for src in PACKAGES:
        cells = "".join((str(e[(src, dst)]) if e[(src, dst)] else "." if dst != src else "-").rjust(width) for dst in PACKAGES)
        lines.append(f"{src} (layer {LAYERS[src]})".ljust(width + 8) + cells)
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tland.layout", description=__doc__.split("\n\n")[0])
    p.add_argument("--root", type=Path, default=REPO, help="repository root (default: this checkout)")
    p.add_argument("-v", "--verbose", action="store_true", help="also list every cross-package import")
    args = p.parse_args(argv)
    imports = scan(args.root)
    print("package dependencies (import statements of production code, tests not counted)\n")
    print(table(imports))
    if args.verbose:
        print()
        for i in imports:
            if i.target_top in LAYERS and i.target_top != i.package:
                print(f"  {i.where()}: {i.target}")
    bad = violations(imports) + [f"import cycle {c}" for c in cycles(imports)]
    if bad:
        print(f"\n{len(bad)} layer violation(s):", file=sys.stderr)
        for b in bad:
            print(f"  {b}", file=sys.stderr)
        return 1
    print("\nlayers: ok (protocol <- pad_service, onboard, registry <- sim <- tland)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
