"""The speed ratios the package's targets are stated in, for one checkout or two side by side.

Run:  python benchmarks/ratios.py [--repeats 3] [--rounds 2] [--against PATH] [--cold]

Case 1, IRPD-SMC: one closed-loop run (B = 1) against raw ``mj_step``, B = 256 against raw
``mujoco.batch`` (2 threads), ``env.step()`` in force mode (unwrapped and through ``gym.make``) against raw
``mj_step``; each figure a median of --repeats, measured by benchmarks/throughput.py's own functions.
``--cold`` adds the wall time of ``nsb-mujoco run paper_case1_2d --quiet`` on an empty numba cache, then
warm. ``--against PATH`` (another checkout of the repository, e.g. a ``git worktree`` of an older commit)
measures it too, in its own processes on the same virtual environment (its package first on
PYTHONPATH), alternating with this checkout --rounds times: on a machine whose speed drifts, only figures
measured side by side compare. A script, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent


def measure(repeats: int, benchmarks: Path = HERE) -> dict:
    """The ratios of the package this process imports, through the throughput.py of ``benchmarks``."""
    warnings.filterwarnings("ignore")
    sys.path.insert(0, str(benchmarks))
    from throughput import closed_loop, env_step, load_scenario, raw_mujoco

    S = 2000
    case1 = load_scenario("paper_case1_2d")
    raw = raw_mujoco(case1, 20 * S, 1, repeats)
    steps = max(1000, 16 * S // 256)
    raw_batch = raw_mujoco(case1, steps, 256, repeats, use_batch=True)
    return {"raw mj_step (steps/s)": raw,
            "one run, B = 1 / raw mj_step": closed_loop(case1, "irpd_smc", S, 1, repeats) / raw,
            "B = 256 / raw Batch": closed_loop(case1, "irpd_smc", steps, 256, repeats) / raw_batch,
            "env.step, unwrapped / raw mj_step": env_step("single, unwrapped", 1, 10 * S, repeats) / raw,
            "env.step, gym.make / raw mj_step": env_step("single", 1, 10 * S, repeats) / raw}


def cold_run(pythonpath: str | None) -> dict:
    """Seconds of the first `nsb-mujoco run paper_case1_2d` on an empty numba cache, then of a second one."""
    env = {**os.environ, "XDG_CACHE_HOME": tempfile.mkdtemp()}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    out = {}
    for label in ("first run, empty cache (s)", "second run (s)"):
        start = time.perf_counter()
        subprocess.run([str(Path(sys.executable).parent / "nsb-mujoco"), "run", "paper_case1_2d", "--quiet", "--out",
                        tempfile.mkdtemp()], env=env, cwd=tempfile.gettempdir(), check=True, capture_output=True)
        out[label] = time.perf_counter() - start
    return out


def one(checkout: Path, repeats: int, cold: bool) -> dict:
    """The figures of ``checkout``, measured in a process of its own."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    code = (f"import json, sys; sys.path.insert(0, {str(HERE)!r}); import ratios; "
            f"print(json.dumps(ratios.measure({repeats}, ratios.Path({str(checkout / 'benchmarks')!r}))))")
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tempfile.gettempdir(), check=True,
                         capture_output=True, text=True)
    figures = json.loads(out.stdout.strip().splitlines()[-1])
    if cold:
        figures.update(cold_run(str(checkout)))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--against", type=Path, help="another checkout of the repository, measured alternately")
    parser.add_argument("--cold", action="store_true", help="also the first run on an empty numba cache")
    args = parser.parse_args()
    checkouts = [("this", HERE.parent)] + ([("against", args.against.resolve())] if args.against else [])
    for name, path in checkouts:
        if not (path / "nsb_mujoco").is_dir() or not (path / "benchmarks" / "throughput.py").is_file():
            parser.error(f"{path}: not a checkout of the repository (no nsb_mujoco/ or benchmarks/throughput.py)")
    rows = []
    for r in range(args.rounds):
        for name, path in checkouts:
            rows.append((f"{name}, round {r + 1}", one(path, args.repeats, args.cold)))
    keys = list(rows[0][1])
    print("| | " + " | ".join(label for label, _ in rows) + " |")
    print("|---|" + "---|" * len(rows))
    for key in keys:
        cells = [(f"{v[key]:,.0f}" if v[key] > 100 else f"{v[key]:.3f}") for _, v in rows]
        print(f"| {key} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
