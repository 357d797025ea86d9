"""Re-record tests/data/default_bench_metrics.json from a run of the default bench at the current commit.

Run:  python tests/record_golden.py

Only on purpose, when a change is meant to move the default bench's numbers; commit the new file on
its own, saying why the numbers moved.
"""

import json
import subprocess
from pathlib import Path

from nsb_mujoco.bench import plan, run_units
from nsb_mujoco.core.metrics import METRIC_KEYS, VERDICT_KEYS

KEYS = ("scenario", "controller", "seed", "status", *VERDICT_KEYS, *METRIC_KEYS)


def main() -> None:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            check=True).stdout.strip()
    rows = []
    for unit in plan(["paper_case1_2d", "paper_case2_3d"]):
        rows += run_units([unit], keep_trajectory=False)[0].rows
    path = Path(__file__).parent / "data" / "default_bench_metrics.json"
    path.write_text(json.dumps({"recorded_at": commit, "metrics": [{k: r[k] for k in KEYS} for r in rows]},
                               indent=1) + "\n")
    print(f"wrote {path} ({len(rows)} runs, commit {commit})")


if __name__ == "__main__":
    main()
