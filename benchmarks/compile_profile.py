"""Where the first compile of a run goes: numba's compile events per function, on an empty cache.

Run:  python benchmarks/compile_profile.py [SCENARIO] [CONTROLLER]   (default paper_case1_2d irpd_smc)

The package's cache directory is pointed at a fresh temporary folder (XDG_CACHE_HOME) before the package is
imported; every compile runs in this process (the one driver and its callees, one after another), so that each
function's compile is seen. Prints, per function, the number of compiles, its inclusive seconds (callees compiled inside
it included) and its exclusive seconds (without them), largest exclusive first, then the process's CPU time.
"""

import os
import sys
import tempfile
import time

os.environ["XDG_CACHE_HOME"] = tempfile.mkdtemp(prefix="nsb-compile-profile-")

from numba.core import event  # noqa: E402

stack, spans = [], []


class Spans(event.Listener):
    def on_start(self, e):
        stack.append((e.data["dispatcher"].py_func.__qualname__, time.perf_counter(), []))

    def on_end(self, e):
        name, start, children = stack.pop()
        total = time.perf_counter() - start
        spans.append((name, total, total - sum(children)))
        if stack:
            stack[-1][2].append(total)


def main(scenario="paper_case1_2d", controller="irpd_smc") -> None:
    event.register("numba:compile", Spans())
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate

    cpu, wall = time.process_time(), time.perf_counter()
    simulate(load_scenario(scenario, ["duration=0.01"]), controller)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    by_name = {}
    for name, total, own in spans:
        count, inclusive, exclusive = by_name.get(name, (0, 0.0, 0.0))
        by_name[name] = (count + 1, inclusive + total, exclusive + own)
    print(f"{'function':<40} {'compiles':>8} {'inclusive s':>12} {'exclusive s':>12}")
    for name, (count, inclusive, exclusive) in sorted(by_name.items(), key=lambda kv: -kv[1][2]):
        if exclusive >= 0.05:
            print(f"{name:<40} {count:>8} {inclusive:>12.2f} {exclusive:>12.2f}")
    print(f"\n{len(spans)} compiles; exclusive sum {sum(s[2] for s in spans):.1f} s; "
          f"the run {wall:.1f} s wall, {cpu:.1f} s CPU (NUMBA_OPT={os.environ.get('NUMBA_OPT', 'default')})")


if __name__ == "__main__":
    main(*sys.argv[1:])
