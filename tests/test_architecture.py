"""The package's shape: no import cycle, the math (core/) free of MuJoCo and Gymnasium, every subpackage
installed by discovery, and compiled code that a second process loads instead of compiling."""

import ast
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "nsb_mujoco"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """The modules a file imports (anywhere in it, lazily or not), absolute names."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            out.add(base)
            out.update(f"{base}.{alias.name}" for alias in node.names)  # from package import submodule
    return out


def package_graph() -> dict[str, set[str]]:
    """Module → the package's modules it imports (a module's own parent packages, which every import of it
    runs first anyway, left out)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}

    def parent(name, other):
        return name.startswith(other + ".")
    return {name: {m for m in imports_of(path) if m in modules and m != name and not parent(name, m)}
            for name, path in modules.items()}


def test_no_import_cycle_in_the_package():
    graph = package_graph()
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycle = stack[stack.index(nxt):] + [nxt]
                pytest.fail("import cycle: " + " → ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_core_imports_neither_mujoco_nor_gymnasium_nor_the_layers_above():
    banned = ("mujoco", "gymnasium", "pettingzoo", "matplotlib", "nsb_mujoco.sim", "nsb_mujoco.envs",
              "nsb_mujoco.bench", "nsb_mujoco.render", "nsb_mujoco.cli")
    for path in (PACKAGE / "core").rglob("*.py"):
        for name in imports_of(path):
            assert not any(name == b or name.startswith(b + ".") for b in banned), f"{path.relative_to(ROOT)}: {name}"


def test_only_the_simulation_and_the_renderer_touch_mujoco():
    allowed = ("nsb_mujoco.sim", "nsb_mujoco.render", "nsb_mujoco.cli")  # cli: mutes MuJoCo's printed warnings
    for path in PACKAGE.rglob("*.py"):
        name = module_name(path)
        if any(name == a or name.startswith(a + ".") for a in allowed):
            continue
        assert not any(m == "mujoco" or m.startswith("mujoco.") for m in imports_of(path)), name


def test_every_subpackage_imports_from_a_non_editable_install(tmp_path):
    source, target = tmp_path / "source", tmp_path / "site"
    source.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for name in ("nsb_mujoco", "assets", "scenarios"):  # a copy: the build writes build/ where it runs
        shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(source)],
                   check=True, capture_output=True, cwd=tmp_path)
    code = textwrap.dedent(f"""
        import importlib, pkgutil
        import nsb_mujoco
        assert nsb_mujoco.__file__.startswith({str(target)!r}), nsb_mujoco.__file__
        names = [m.name for m in pkgutil.walk_packages(nsb_mujoco.__path__, "nsb_mujoco.")]
        for name in names:
            if name not in ("nsb_mujoco.envs.pettingzoo", "nsb_mujoco.envs.sb3"):  # optional extras
                importlib.import_module(name)
        from nsb_mujoco.scenario import load_scenario, shipped_scenarios
        from nsb_mujoco.sim.model import build_model
        assert "paper_case1_2d" in shipped_scenarios()
        build_model(load_scenario("paper_case2_3d"))  # the MJCF assets are installed too
        from nsb_mujoco.variants import load_variants
        assert "irpd_smc_aw" in load_variants()  # and the shipped sets (scenarios/sets)
        print(len(names))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(target)})
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[-1]) >= 30


COUNT_COMPILES = textwrap.dedent("""
    import sys
    from numba.core import event
    compiled = []

    class Count(event.Listener):
        def on_start(self, e):
            compiled.append(e.data["dispatcher"].py_func.__qualname__)

        def on_end(self, e):
            pass

    event.register("numba:compile", Count())
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate
    simulate(load_scenario("paper_case1_2d", ["duration=0.01"]), "irpd_smc")
    print(len(compiled), *compiled)
""")


def test_a_second_process_compiles_nothing(tmp_path):
    """The compiled functions live at module level with numba's disk cache: a process that runs what an
    earlier one ran loads it (an environment's own NUMBA_CACHE_DIR is neither used nor written)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "users_own_numba_cache")}
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", COUNT_COMPILES], capture_output=True, text=True, env=env,
                             cwd=tmp_path)
        assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "0", out.stdout
    assert not (tmp_path / "users_own_numba_cache").exists()


def test_the_cache_directory_is_keyed_to_the_compiled_sources(tmp_path):
    from nsb_mujoco.core import jit

    for folder in jit.COMPILED_SOURCES:
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "a.py").write_text("@jit\ndef f(x):\n    return 1\n")
    (tmp_path / "sim" / "plain.py").write_text("x = 1\n")
    (tmp_path / "core" / "kinds.py").write_text("ROW = record_type({'a': 'f8'})\n")
    before = jit.source_digest(tmp_path)
    (tmp_path / "sim" / "plain.py").write_text("x = 2\n")  # no compiled code: the cache stays
    assert jit.source_digest(tmp_path) == before
    (tmp_path / "sim" / "a.py").write_text("@jit\ndef f(x):\n    return 2\n")  # a row function changed elsewhere
    changed = jit.source_digest(tmp_path)
    assert changed != before
    (tmp_path / "core" / "kinds.py").write_text("ROW = record_type({'a': 'i8'})\n")  # a record compiled code takes
    assert jit.source_digest(tmp_path) != changed
    assert jit.source_digest() in jit.CACHE_DIR
    # the package's own: its Python-only modules are out, every module with compiled code in
    names = {path.relative_to(jit.PACKAGE).as_posix() for path in jit.compiled_modules()}
    assert {"sim/stages.py", "sim/state.py", "sim/plant.py", "core/metrics/step.py", "core/outer.py", "core/jit.py",
            "core/controllers/rbf.py"} <= names
    assert not names & {"sim/loop.py", "sim/setup.py", "sim/batch.py", "sim/drive.py", "sim/trajectory.py",
                        "sim/window.py", "sim/model.py"}


def test_no_record_field_is_shadowed_in_plain_python():
    """Under NUMBA_DISABLE_JIT a record is an np.record, whose own attributes (size, data, shape, ...) would hide
    a field of the same name: no record type of the package may use one."""
    import numpy as np

    from nsb_mujoco.core import metrics, outer
    from nsb_mujoco.core.controllers import laws
    from nsb_mujoco.core.tasks import base, registry
    from nsb_mujoco.sim import plant, state

    kinds = {f"{m.__name__}.{n}": getattr(m, n) for m in (state, plant, outer, metrics, base, registry, laws)
             for n in dir(m)
             if isinstance(getattr(m, n), np.dtype) and getattr(m, n).names}
    taken = set(dir(np.record))
    assert len(kinds) > 15
    for name, kind in kinds.items():
        assert not taken & set(kind.names), f"{name}: {sorted(taken & set(kind.names))}"


def test_plain_python_runs_the_same_numbers(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same functions as Python (for pdb): the same log as compiled."""
    code = textwrap.dedent("""
        import sys
        import numpy as np
        from nsb_mujoco.scenario import load_scenario
        from nsb_mujoco.sim import simulate
        traj = simulate(load_scenario("paper_case2_3d", ["duration=0.004"]), "irpd_smc", log_every=1)
        np.save(sys.argv[1], np.stack([traj.q_d[0], traj.tau_cmd[0], traj.tau_applied[0]]))
    """)
    for name, flag in (("jit", "0"), ("python", "1")):
        out = subprocess.run([sys.executable, "-c", code, str(tmp_path / name)], capture_output=True, text=True,
                             env={**os.environ, "NUMBA_DISABLE_JIT": flag}, cwd=tmp_path)
        assert out.returncode == 0, out.stderr
    import numpy as np

    np.testing.assert_allclose(np.load(tmp_path / "python.npy"), np.load(tmp_path / "jit.npy"), rtol=1e-12, atol=1e-12)


def test_the_codes_compiled_code_compares_with_are_the_indices_of_their_words():
    """Compiled code compares a record's integer field with named codes; each must be its word's index in the
    tuple the record is filled from (a fault's kind: schedules.faults.FAULT_KINDS)."""
    from nsb_mujoco.core import outer
    from nsb_mujoco.core.controllers import base
    from nsb_mujoco.schedules.faults import FAULT_KINDS
    from nsb_mujoco.sim import state

    assert [state.ACTUATOR_FAILURE, state.ACTUATOR_BIAS, state.SENSOR_DROPOUT, state.ROBOT_LOST] == [
        FAULT_KINDS.index(k) for k in ("actuator_failure", "actuator_bias", "sensor_dropout", "robot_lost")]
    assert outer.RING_JACOBIANS[outer.PAPER_JACOBIAN] == "paper" and outer.CHI_MODES[outer.ADAPTIVE_CHI] == "adaptive"
    assert (outer.FEEDFORWARDS[outer.RADIAL_FEEDFORWARD], outer.FEEDFORWARDS[outer.TRANSLATION_FEEDFORWARD]) == (
        "radial", "translation")
    assert outer.EVALUATE_ON[outer.ON_REFERENCE] == "reference"
    assert (base.SWITCH_FUNCTIONS[base.SIGN], base.ANTI_WINDUP[base.NO_ANTI_WINDUP],
            base.RBF_INPUTS[base.RELATIVE_INPUT]) == ("sign", "none", "relative")


def test_the_loops_bundle_is_laid_out_from_its_parts_namedtuples():
    """The bundle's arrays, in order, are the fields of its parts (state.loop_parts): the names, the part bounds
    the compiled unpacking slices by, and the arrays a loop hands over agree; unpack gives each part back."""
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import stages, state
    from nsb_mujoco.sim.loop import ClosedLoop

    names = [name for name, _, _ in stages.LOOP_SPEC]
    expected = []
    for name, part in state.loop_parts():
        first, last = state.part_bounds()[name]
        fields = part._fields if part is not None else (None,)
        assert last - first == len(fields)
        expected += [f"{name}_{f}" if f else name for f in fields]
        assert names[first:last] == expected[first:last]
    assert names == expected and len(set(names)) == len(names)
    loop = ClosedLoop(load_scenario("paper_case1_2d", ["duration=0.01"]), "irpd_smc")
    record = loop.step_arguments()[5][0]  # the bundle the driver gets: each array's address under its name
    for name, array in (("setup_ring_order", loop.setup.ring_order), ("state_axes", loop.state.axes),
                        ("record_sums", loop.record.sums), ("control_memory", loop.control.memory),
                        ("control_gains", loop.control.gains),
                        ("work_task3", loop.work[0][0]), ("scratch", loop.work[0][-1]),
                        ("env_collide_at", loop.env.collide_at) if len(loop.env.collide_at) else ("plant", loop.plant.rows)):
        assert record[name] == array.ctypes.data, name
