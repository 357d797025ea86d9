"""``nsb-mujoco list``: the shipped scenarios, controllers, suites and variants."""

from __future__ import annotations

import sys

from .common import EXIT_OK


def _cmd_list(args) -> int:
    from ..core.controllers import CONTROLLERS, controller_class
    from ..scenario import load_scenario, shipped_scenarios
    from ..suites import load_suites
    from ..variants import load_variants

    # every file read and checked before the first line: a bad --variants or --suites is one line, nothing else
    suites = load_suites(getattr(args, "suites", None))
    variants = load_variants(getattr(args, "variants", None))
    scenarios = [(name, load_scenario(name)) for name in shipped_scenarios()]
    print("scenarios:")
    for name, sc in scenarios:
        print(f"  {name:<24} {sc.dim}D, {sc.n} robots, {sc.duration:g} s  {sc.description}")
    print("controllers:")
    for name in CONTROLLERS:
        cls = controller_class(name)
        print(f"  {name:<24} {(sys.modules[cls.__module__].__doc__ or '').splitlines()[0]}")
    print("suites (bench --suite NAME):")
    for name, entry in suites.items():
        print(f"  {name:<24} {len(entry.scenarios)} scenarios: {entry.description}")
    print("variants (--controllers NAME; --variants FILE adds more):")
    for name, variant in variants.items():
        print(f"  {name:<24} {variant.description or variant.controller}")
    return EXIT_OK
