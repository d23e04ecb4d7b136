"""The examples/ scripts run as documented, from another directory."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _table(stdout: str) -> dict[str, tuple[float, float, float]]:
    """{controller: (rms, max, ss)} [mm] from the printed table."""
    rows = re.findall(r"^(\S+)\s+(\d+\.\d+)\s+(\d+\.\d+)\s+(\d+\.\d+)\s+ok$", stdout, re.M)
    return {name: (float(a), float(b), float(c)) for name, a, b, c in rows}


def test_run_two_controllers(tmp_path: Path) -> None:
    out = tmp_path / "figs" / "two.png"
    # 5 s: the ramp ends at 3 s, so the 2 s steady-state window still follows it
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / "run_two_controllers.py"), "--out", str(out),
         "--duration", "5.0"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr

    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 10_000, len(data)
    standard = sorted(p.name for p in out.parent.glob("paper-fig5-*.png"))
    assert "paper-fig5-error.png" in standard, standard
    for path in out.parent.glob("paper-fig5-*.png"):
        assert path.read_bytes().startswith(PNG_MAGIC), path

    table = _table(result.stdout)
    assert set(table) == {"pd", "l1pd"}, result.stdout
    pd_ss, l1pd_ss = table["pd"][2], table["l1pd"][2]
    assert 50.0 < pd_ss < 200.0, result.stdout  # PD sags ~100 mm under the 10 kg object
    assert l1pd_ss < pd_ss / 10, result.stdout  # L1 + PD recovers it (~2.5 mm)
    assert table["l1pd"][0] < table["pd"][0], result.stdout  # and the rms error too
