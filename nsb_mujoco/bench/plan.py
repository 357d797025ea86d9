"""The benchmark's plan: scenarios × grid points × controllers, validated before any run starts.

One unit is one scenario variant with one controller (or a named variant of one: nsb_mujoco.variants);
its seeds run as one batch.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from dataclasses import dataclass

from ..core.controllers import CONTROLLERS, make_scenario_controller
from ..errors import ScenarioError
from ..scenario import Override, blamed, load_scenario, parse_override
from ..sim import check_size
from ..suites import DEFAULT_SUITE, suite



@dataclass(frozen=True)
class RunUnit:
    """One scenario variant with one controller; its seeds run as one batch."""

    scenario: str  # shipped name or path, as given
    name: str  # the scenario's name
    overrides: tuple  # --set strings, then the grid point's, then the variant's keys
    grid: tuple  # ((key, value), ...) of this grid point
    controller: str  # its name in results, tables and files: a controller or a variant
    seeds: tuple
    duration: float | None = None
    law: str = ""  # the controller that runs (a variant's controller); "" = controller

    def load(self):
        """The scenario as this unit runs it: its overrides, and its duration (validated as it runs)."""
        return load_scenario(self.scenario, self.overrides + duration_override(self.duration))

    @property
    def runs(self) -> str:
        """The controller that runs: the law of a variant, else the controller itself."""
        return self.law or self.controller

    @property
    def key(self) -> tuple:
        return (self.name, self.controller, *[v for _, v in self.grid])

    @property
    def slug(self) -> str:
        return figure_tag(self.name, self.grid) + "__" + safe_name(self.controller)


def duration_override(duration) -> tuple:
    """``--duration`` as the scenario key it sets before validation (so that a file too long to run runs
    shorter), or nothing."""
    return () if duration is None else (Override(f"duration={float(duration)!r}", "--duration", f"{duration:g}"),)


def parse_grid(texts) -> list[tuple[str, list]]:
    """``key=v1,v2,...`` → (key, [values]); values parsed as YAML, one list item per comma."""
    grid = []
    for text in texts:
        if "=" not in text:
            raise ScenarioError(f"--grid {text!r}: expected key=v1,v2,..., e.g. robots.mass=1,2")
        key, _, values = text.partition("=")
        items = [v for v in _split_top_level(values)]
        if not key.strip() or not items or any(not v.strip() for v in items):
            raise ScenarioError(f"--grid {text!r}: expected key=v1,v2,... with non-empty values")
        parsed = [parse_override(f"{key.strip()}={v}", "--grid")[1] for v in items]
        if key.strip() in {k for k, _ in grid}:
            raise ScenarioError(f"--grid {text!r}: key {key.strip()!r} is swept twice")
        for k, value in enumerate(parsed):  # 5 and 5.0 are one value (the same runs, counted twice)
            if any(value == earlier and type(value) in (type(earlier), int, float) for earlier in parsed[:k]):
                raise ScenarioError(f"--grid {text!r}: the value {items[k].strip()} is listed twice")
        grid.append((key.strip(), parsed))
    return grid


def _split_top_level(text: str) -> list[str]:
    """Split on commas outside brackets, so that ``[1,2],[3,4]`` gives two values."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return out


def resolve_controllers(spec: str | None, variants: dict | None = None) -> list[str]:
    """The names of ``--controllers``: a comma-separated list of built-ins, variants (``variants``: name →
    Variant), module:Class and ``all`` (the built-ins); a name twice is refused."""
    if spec is None or spec == "all":
        return list(CONTROLLERS)
    variants = variants or {}
    names = [c.strip() for c in spec.split(",") if c.strip()]
    names = [n for c in names for n in (CONTROLLERS if c == "all" else [c])]  # all,irpd_smc_aw: the five and one
    if not names:
        raise ScenarioError("--controllers: expected a comma-separated list of controllers, or all")
    for name in names:
        if ":" not in name and name not in CONTROLLERS and name not in variants:
            raise ScenarioError(f"--controllers: unknown controller {name!r} (valid: {', '.join(CONTROLLERS)}, "
                                f"a variant ({', '.join(variants) or 'none'}), module:Class, or policy:PATH)")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ScenarioError(f"--controllers: {twice[0]!r} is listed twice")
    return names


def plan(scenarios=(), controllers=None, seeds: int = 1, duration=None, overrides=(), grid=(),
         variants: dict | None = None, first_seed: int = 0) -> list[RunUnit]:
    """All the work of a bench, every scenario variant and controller validated first; ``variants``
    (name → nsb_mujoco.variants.Variant) the named variants ``controllers`` may list. Each unit runs the
    scenario's seed plus first_seed … first_seed + seeds − 1."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ScenarioError(f"--seeds: expected a positive number of seeds, got {seeds}")
    if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed < 0:
        raise ScenarioError(f"--first-seed: expected a non-negative seed, got {first_seed}")
    if duration is not None and not 0 < duration < math.inf:
        raise ScenarioError(f"--duration: expected a positive number of seconds, got {duration}")
    variants = variants or {}
    names = resolve_controllers(controllers, variants)
    grid = parse_grid(grid) if grid and isinstance(grid[0], str) else list(grid)
    units = []
    for scenario in scenarios or suite(DEFAULT_SUITE).scenarios:  # the default bench: the paper suite
        for point in itertools.product(*[[(k, v) for v in values] for k, values in grid]):
            extra = tuple(overrides) + tuple(Override(f"{k}={json.dumps(v)}", "--grid") for k, v in point)
            sc = load_scenario(scenario, extra + duration_override(duration))
            point = tuple((k, grid_text(v)) for k, v in point)
            check_size(sc, seeds, duration)  # seeds run as one batch: refuse one too large before any run
            for name in names:
                variant = variants.get(name)
                if variant is None:
                    _check_controller(sc, name)
                    units.append(RunUnit(scenario, sc.name, extra, point, name,
                                         tuple(sc.seed + first_seed + i for i in range(seeds)), duration))
                    continue
                unit = RunUnit(scenario, sc.name, extra + variant.overrides(), point, name,
                               tuple(sc.seed + first_seed + i for i in range(seeds)), duration, variant.controller)
                try:
                    _check_controller(unit.load(), variant.controller)
                except ScenarioError as err:
                    if str(err).startswith(f"variant {name} "):  # a key of the variant's own: it names the variant
                        raise
                    raise ScenarioError(f"variant {name} ({variant.source}): {err}") from None
                units.append(unit)
    labels = {}
    for u in units:
        other = labels.setdefault(u.key, u.scenario)
        if other != u.scenario:
            raise ScenarioError(f"{u.scenario}: has the same name {u.name!r} as {other}: give one a different name")
    return units


def _check_controller(scenario, name: str) -> None:
    """Refuse a controller that does not exist or whose options are bad (ScenarioError). A module:Class
    whose constructor raises is the user's code failing, not bad input: its units run and record the error.
    A module:Class is imported here but never built: its constructor is user code, which runs in the unit's
    worker process only (a thread, a child process or an os.chdir it starts stays there)."""
    from ..envs.learned import check_policy, is_policy

    if is_policy(name):  # a saved policy (envs.learned): its card, its extra, its spaces

        check_policy(scenario, name)
        return
    if ":" in name:
        _check_plugin(scenario, name)
        return
    try:
        make_scenario_controller(name, scenario.controller, scenario.source)
    except ScenarioError as err:  # a bad option that a --set gave: the message names the --set
        raise blamed(err, scenario.source, scenario.overrides) from None
    except KeyboardInterrupt:
        raise
    except BaseException:
        if ":" not in name:
            raise


def grid_text(value) -> str:
    """A swept value as it stands in results.csv and file names: YAML/JSON flow style."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


def safe_name(text) -> str:
    """text for a file name: lower case, every run of characters outside [a-z0-9_.-] one "-"."""
    return re.sub(r"[^a-z0-9_.-]+", "-", str(text).lower()).strip("-") or "-"


def figure_tag(name: str, grid) -> str:
    """The prefix of a scenario variant's files: its name, then __key-value per swept key (safe_name)."""
    return safe_name(name) + "".join(f"__{safe_name(k.split('.')[-1])}-{safe_name(grid_text(v))}" for k, v in grid)


def _check_plugin(scenario, name: str) -> None:
    """A module:Class's class and options, checked without building it: the class imports and has the
    protocol's methods (reset, __call__: either protocol's, base.as_controller), and its options fit its Gains dataclass (a GainsController) or its
    constructor's signature."""
    import inspect

    from ..core.controllers import GainsController, controller_class, controller_overrides, option_paths
    from ..core.controllers.base import NEW_METHODS, configure

    section, source = scenario.controller, scenario.source
    try:
        cls = controller_class(name)
        missing = [m for m in ("reset", "__call__") if not any(m in vars(k) for k in cls.__mro__ if k is not object)]
        if missing:
            raise ScenarioError(f"controller {name!r}: does not implement the controller protocol "
                                f"(name, {NEW_METHODS}, __call__(ControlInput))")
        options = controller_overrides(name, section)
        if issubclass(cls, GainsController):
            configure(cls.Gains, options, getattr(cls, "name", name), option_paths(name, section))
            return
        try:
            inspect.signature(cls).bind(**options)
        except TypeError as err:
            raise ScenarioError(f"controller {name!r}: bad options ({err})") from None
        except ValueError:  # no signature to read: the worker finds out
            pass
    except ScenarioError as err:
        raise ScenarioError(f"{source}: {err}") from None
