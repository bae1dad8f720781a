from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from uavrel.cli import app

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real-views"


def test_relpose_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "cam.yaml"
    bad.write_text("fx: 1\n")
    img = tmp_path / "a.png"
    img.write_bytes(b"not an image")
    r = CliRunner().invoke(app, ["vision", "relpose", str(img), str(img), "--camera", str(bad)])
    assert r.exit_code == 2 and "error:" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(app, ["vision", "relpose", str(tmp_path / "none.png"), str(img), "--camera", str(bad)])
    assert r.exit_code == 2


@pytest.mark.skipif(not REAL.exists(), reason="real-views data not present")
def test_relpose_on_a_middlebury_pair() -> None:
    d = REAL / "middlebury-templeRing"
    r = CliRunner().invoke(app, ["vision", "relpose", str(d / "templeR0018.png"), str(d / "templeR0019.png"),
                                 "--camera", str(d / "templeR_par.txt"), "--features", "1000"])
    assert r.exit_code == 0, r.output
    assert "inliers" in r.output and "error rotation" in r.output
