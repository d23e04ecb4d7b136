"""The Python API example of docs/python-api.md runs as printed, from another directory.

(The example lived in the README before the README became a front page; the test keeps
its name.)"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "python-api.md"
SECTION = "## The control loop by hand"


def test_python_api_example_runs_and_prints_the_quoted_error(tmp_path: Path) -> None:
    text = DOC.read_text(encoding="utf-8")
    assert SECTION in text, f"{DOC.name} has no section {SECTION!r}"
    section = text[text.index(SECTION):]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    script = tmp_path / "example.py"
    script.write_text(code)
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                            cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    numbers = [float(x) for x in re.findall(r"-?\d+\.\d+", result.stdout)]
    assert abs(numbers[0] - 1.5) < 0.05 and abs(numbers[1] + 1.4) < 0.05  # "about [1.5, -1.4]"
