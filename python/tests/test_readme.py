"""The README's Python example runs as written (from a folder that holds the repository's data/)."""

import os
import re
import subprocess
import sys

from conftest import ROOT


def readme_python_examples():
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_readme_python_example_runs(tmp_path):
    blocks = readme_python_examples()
    assert blocks, "README.md: no ```python block in the Python section"
    os.symlink(ROOT / "data", tmp_path / "data")
    for code in blocks:
        run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                             text=True, timeout=600)
        assert run.returncode == 0, run.stderr
    assert (tmp_path / "calibration.toml").exists()
