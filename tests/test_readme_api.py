"""The README's Python API example runs as printed, from another directory."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_api_example_runs_and_prints_the_quoted_error(tmp_path: Path) -> None:
    text = README.read_text()
    section = text[text.index("## Python API"):]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    script = tmp_path / "example.py"
    script.write_text(code)
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                            cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    numbers = [float(x) for x in re.findall(r"-?\d+\.\d+", result.stdout)]
    assert abs(numbers[0] - 1.5) < 0.05 and abs(numbers[1] + 1.4) < 0.05  # "about [1.5, -1.4]"
