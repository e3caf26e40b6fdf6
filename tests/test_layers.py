"""The layers point one way: protocol <- pad_service, onboard, registry <- sim <- tland.

Every production file's imports are read with ast (tland.layout, the same code as
`make check-layout`); a failure names file:line and why.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

from tland import layout


def test_no_package_imports_a_package_above_it_or_a_sibling_product():
    bad = layout.violations(layout.scan())
    assert not bad, "layer violations:\n  " + "\n  ".join(bad)


def test_the_parts_of_a_package_import_each_other_one_way():
    found = layout.cycles(layout.scan())
    assert not found, "import cycles:\n  " + "\n  ".join(found)


def test_every_product_package_is_scanned():
    scanned = {i.package for i in layout.scan()}
    assert {"protocol", "pad_service", "onboard", "registry", "sim", "tland"} <= scanned


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    for pkg in layout.PACKAGES:
        (root / pkg).mkdir(exist_ok=True)
        (root / pkg / "__init__.py").touch()
    return root


def test_imports_at_any_depth_and_in_every_form_are_seen(tmp_path):
    root = _tree(tmp_path, {
        "onboard/detect/__init__.py": "",
        "onboard/detect/a.py": """
            import protocol.keys
            from typing import TYPE_CHECKING
            if TYPE_CHECKING:
                from pad_service.config import X          # line 5: a sibling, even for types only
            def f():
                import sim.render as r                    # line 7: function level
                from . import b                           # line 8: relative, onboard.detect.b
                from .. import perception_types           # line 9: relative, onboard.perception_types
                importlib.import_module("registry.store") # line 10: by name
            """,
        "onboard/detect/b.py": "",
        "onboard/perception_types.py": "",
    })
    imps = layout.file_imports(root / "onboard/detect/a.py", root)
    assert [(i.line, i.target) for i in imps] == [
        (2, "protocol.keys"), (3, "typing"), (5, "pad_service.config"), (7, "sim.render"),
        (8, "onboard.detect.b"), (9, "onboard.perception_types"), (10, "registry.store")]
    bad = layout.violations(imps)
    assert [b.split(":")[1] for b in bad] == ["5", "7", "10"]
    assert "siblings" in bad[0] and "above" in bad[1] and "siblings" in bad[2]
    assert all(b.startswith("onboard/detect/a.py:") for b in bad)


def test_test_helpers_and_the_top_of_sim_are_refused(tmp_path):
    root = _tree(tmp_path, {
        "registry/testing.py": "",
        "registry/bench.py": "from registry.testing import start\n",
        "sim/closedloop.py": "from sim.experiments import common\n",
        "sim/experiments/__init__.py": "",
        "sim/experiments/common.py": "from sim.testing import pad\n",
        "sim/testing/__init__.py": "",
    })
    bad = layout.violations(layout.scan(root))
    assert len(bad) == 2, bad
    assert bad[0].startswith("registry/bench.py:1:") and "test helpers" in bad[0]
    assert bad[1].startswith("sim/closedloop.py:1:") and "top of sim" in bad[1]


def test_a_cycle_between_two_parts_of_a_package_is_reported_with_both_lines(tmp_path):
    root = _tree(tmp_path, {
        "onboard/detect/__init__.py": "",
        "onboard/detect/detector.py": "\nfrom onboard.estimate.imu_aided import yaw\n",
        "onboard/estimate/__init__.py": "",
        "onboard/estimate/imu_aided.py": "def f():\n    from onboard.detect.detector import Detection\n",
    })
    (found,) = layout.cycles(layout.scan(root))
    assert found.startswith("onboard.detect -> onboard.estimate -> onboard.detect")
    assert "onboard/detect/detector.py:2" in found and "onboard/estimate/imu_aided.py:2" in found


def test_check_layout_prints_the_table_and_fails_on_a_violation(tmp_path, capsys):
    assert layout.main([]) == 0
    out = capsys.readouterr().out
    assert "importer \\ imported" in out and "layers: ok" in out
    root = _tree(tmp_path, {"protocol/keys.py": "from onboard import x\n"})
    assert layout.main(["--root", str(root)]) == 1
    assert "protocol/keys.py:1" in capsys.readouterr().err
