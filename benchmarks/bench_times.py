"""Wall time of the default bench with and without figures, and the time of each figure.

Run:  python benchmarks/bench_times.py [--repeats 3] [--no-write]

Runs ``nsb-mujoco bench`` (warm: the numba cache is filled by a first run that is not counted) with
and without ``--no-figures``, alternately, --repeats times each, and then draws every figure of the
default bench again from its saved figure data, --repeats times, timing each. Prints medians and
writes them into BENCHMARKS.md (section "The default bench"). This is a script, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _report import cpu_model, write_section
from nsb_mujoco.bench import plan
from nsb_mujoco.bench.figures import run_figure, scenario_figures
from nsb_mujoco.bench.plan import figure_tag

COMMAND = [sys.executable, "-m", "nsb_mujoco.cli", "bench", "--quiet"]


def bench_seconds(out: Path, extra) -> float:
    start = time.perf_counter()
    subprocess.run(COMMAND + ["--out", str(out), *extra], check=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        bench_seconds(tmp / "warm", [])  # fills the cache; its output is drawn again below
        full, bare = [], []
        for k in range(args.repeats):
            full.append(bench_seconds(tmp / f"full{k}", []))
            bare.append(bench_seconds(tmp / f"bare{k}", ["--no-figures"]))
        size = sum(f.stat().st_size for f in (tmp / "warm" / "trajectories").iterdir())
        times: dict = {}
        by_tag: dict = {}
        for unit in plan():
            with np.load(tmp / "warm" / "trajectories" / f"{unit.slug}.npz") as z:
                data = {key: z[key] for key in z.files}
            by_tag.setdefault(figure_tag(unit.name, unit.grid), {})[unit.controller] = data
            for _ in range(args.repeats):
                start = time.perf_counter()
                run_figure(data, unit.name, unit.controller, tmp / "fig.png")
                times.setdefault("per controller", []).append(time.perf_counter() - start)
        for tag, runs in by_tag.items():
            for _ in range(args.repeats):
                start = time.perf_counter()
                paths = scenario_figures(runs, tag, tmp / "figs")
                times.setdefault("comparison figures", []).append((time.perf_counter() - start) / len(paths))
    ratio = statistics.median(full) / statistics.median(bare)
    lines = ["## The default bench", "",
             f"`python benchmarks/bench_times.py` (medians of {args.repeats}, warm numba cache); machine: {cpu_model()}.",
             "", "| what | median |", "|---|---|",
             f"| `nsb-mujoco bench` (figures, the default) | {statistics.median(full):.1f} s |",
             f"| `nsb-mujoco bench --no-figures` | {statistics.median(bare):.1f} s |",
             f"| ratio | {ratio:.2f} |",
             f"| a controller's figure (7 panels), drawn again from its figure data | "
             f"{statistics.median(times['per controller']):.2f} s |",
             f"| a figure comparing controllers | {statistics.median(times['comparison figures']):.2f} s |",
             f"| `trajectories/` of the default bench | {size / 2 ** 20:.1f} MB |", ""]
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.no_write:
        print(f"wrote {write_section('The default bench', text)}")


if __name__ == "__main__":
    main()
