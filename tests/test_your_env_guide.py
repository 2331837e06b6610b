"""The docs' worked example for a new env runs as written: its files (the blocks after a
`guide-file: NAME` marker) in an empty folder, then its commands (the `guide-commands` block)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guides" / "your-env.md"


def guide_blocks() -> tuple[dict[str, str], str]:
    text = GUIDE.read_text()
    files = dict(re.findall(r"<!-- guide-file: ([\w.]+) -->\n```\w+\n(.*?)```", text, re.S))
    commands = re.search(r"<!-- guide-commands -->\n```bash\n(.*?)```", text, re.S)
    assert files and commands, "docs/guides/your-env.md lost its worked example's markers"
    return files, commands.group(1)


@pytest.mark.slow
def test_the_worked_example_for_a_new_env_runs_from_an_empty_folder(tmp_path):
    pytest.importorskip("mpe2")
    files, commands = guide_blocks()
    assert set(files) == {"my_skills.py", "my_hyperparams.yml"}
    for name, body in files.items():
        (tmp_path / name).write_text(body)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.pop("PYTHONPATH", None)
    run = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", commands], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr[-3000:]
    report = (tmp_path / "logs" / "report" / "report.md").read_text()
    assert "my_hyperparams" in report and "best_fixed_assignment" in report and "random_choice" in report
    assert "solved = seeds >= -12" in report and "normalised: random_choice" in report
    (baselines,) = (tmp_path / "logs" / "baselines").iterdir()
    config = yaml.safe_load((baselines / "best_fixed_assignment" / "config.yml").read_text())
    assert len(config["assignment"]) == 3 and "exhaustive over 27" in config["description"]
