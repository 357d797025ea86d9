"""docs/developing.md's controller of your own (issue 30, item 7): the file it shows is docs/examples/saturated_pd.py
as it is, and a copy of it in a folder of its own runs through the installed command's run, bench and tune exactly
as the doc says (``PYTHONPATH=.`` from that folder), with short durations and few trials."""

import csv
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "saturated_pd.py"
DOC = (ROOT / "docs" / "developing.md").read_text()
SECTION = DOC[DOC.index("### A controller of your own"):DOC.index("### A built-in controller")]
EXE = Path(sys.executable).with_name("nsb-mujoco")
SHORT = ["--duration", "0.2"]


def doc_commands() -> dict:
    """The section's `PYTHONPATH=. nsb-mujoco SUBCOMMAND ...` lines, by subcommand, as argument lists."""
    block = re.search(r"```bash\n(.*?)```", SECTION, re.S).group(1)
    out = {}
    for line in block.splitlines():
        words = shlex.split(line)
        assert words[:2] == ["PYTHONPATH=.", "nsb-mujoco"], line
        out[words[2]] = words[2:]
    return out


def test_the_doc_shows_the_example_file_whole():
    shown = re.search(r"```python\n(.*?)```", SECTION, re.S).group(1)
    assert shown == EXAMPLE.read_text()
    assert "from ." not in shown  # absolute imports: the file works outside the package


def test_the_example_runs_from_a_folder_of_its_own_through_run_bench_and_tune(tmp_path):
    pytest.importorskip("optuna")
    assert EXE.exists(), f"the installed command {EXE} (pip install -e .)"
    folder = tmp_path / "my_controllers"
    folder.mkdir()
    shutil.copy(EXAMPLE, folder)
    # as the doc says: PYTHONPATH=. from the folder (whatever PYTHONPATH this test run has comes after it)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(["."] + [p for p in [os.environ.get("PYTHONPATH")] if p])}
    commands = doc_commands()
    assert sorted(commands) == ["bench", "run", "tune"]

    def run(args):
        proc = subprocess.run([str(EXE), *args], cwd=folder, env=env, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, (args, proc.stdout[-2000:], proc.stderr[-3000:])
        return proc

    run(commands["run"] + SHORT + ["--out", "c1"])
    metrics = json.loads((folder / "c1" / "metrics.json").read_text())
    assert metrics["controller"] == "saturated_pd" and metrics["diverged"] is False
    run(commands["bench"] + SHORT + ["--no-figures", "--quiet"])
    with open(folder / "results" / "results.csv") as fh:
        rows = {r["controller"]: r for r in csv.DictReader(fh)}
    assert sorted(rows) == ["pd_smc", "saturated_pd:SaturatedPD", "saturated_pd:SaturatedPDPython"]
    assert all(r["status"] == "ok" for r in rows.values())
    compiled, python = rows["saturated_pd:SaturatedPD"], rows["saturated_pd:SaturatedPDPython"]
    for key in ("tracking_rms", "torque_peak", "control_variation", "radius_error_final"):  # one law, two forms
        assert float(compiled[key]) == pytest.approx(float(python[key]), rel=1e-12), key
    assert 0 < float(compiled["torque_peak"]) <= 50.0  # the limit
    run(commands["tune"] + SHORT + ["--trials", "2", "--quiet"])
    best = (folder / "tune" / "saturated_pd_SaturatedPD" / "best.yaml").read_text()
    assert "controller: saturated_pd:SaturatedPD" in best and "k_p:" in best and "limit" not in best
