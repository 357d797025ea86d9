"""How the package compiles (core/jit.py): its functions borrow their arrays and compile without numba's
reference counting; the few that allocate count references, and none of those takes an array back from a
borrowing function (it would release a reference it was never given, and free an array still in use)."""

import importlib
import pkgutil

import numpy as np
import pytest
from numba.core import compiler, typed_passes, types
from numba.core.dispatcher import Dispatcher
from numba.core.registry import cpu_target

from nsb_mujoco.core.jit import DISABLED, jit

pytestmark = pytest.mark.skipif(DISABLED, reason="compiles: not under NUMBA_DISABLE_JIT")

COUNTING = {"workspace", "apply_law", "apply_rows", "_fold_log", "_series"}  # the functions that allocate: jit(nrt=True)


def package_functions() -> dict[str, Dispatcher]:
    """Every compiled function of the package's compiled folders, by qualified name."""
    found = {}
    for folder in ("core", "sim"):
        package = importlib.import_module(f"nsb_mujoco.{folder}")
        names = [package.__name__] + [m.name for m in pkgutil.walk_packages(package.__path__, package.__name__ + ".")]
        for name in names:
            for attr, value in vars(importlib.import_module(name)).items():
                if isinstance(value, Dispatcher) and value.py_func.__module__ == name:
                    found[f"{name}.{attr}"] = value
    return found


def holds_array(kind) -> bool:
    if isinstance(kind, types.Array):
        return True
    return isinstance(kind, types.BaseTuple) and any(holds_array(t) for t in kind.types)


def arrays_taken_back(dispatcher: Dispatcher) -> list[str]:
    """The calls in ``dispatcher`` (typed for each signature it was compiled for) to a borrowing compiled
    function whose result holds an array."""
    found = []
    for signature in dispatcher.nopython_signatures:
        interp = compiler.run_frontend(dispatcher.py_func)
        typemap, _, calltypes, _ = typed_passes.type_inference_stage(cpu_target.typing_context,
                                                                     cpu_target.target_context, interp,
                                                                     signature.args, None)
        for expr, call in calltypes.items():
            callee = typemap.get(expr.func.name) if getattr(expr, "op", None) == "call" else None
            if (isinstance(callee, types.Dispatcher) and not callee.dispatcher.targetoptions.get("_nrt")
                    and holds_array(call.return_type)):
                found.append(f"{callee.dispatcher.py_func.__name__} → {call.return_type}")
    return found


def test_only_the_allocating_functions_count_references():
    counting = {name.rsplit(".", 1)[1] for name, d in package_functions().items() if d.targetoptions.get("_nrt")}
    assert counting == COUNTING


def test_no_counting_function_takes_an_array_from_a_borrowing_one():
    from nsb_mujoco.core.controllers import ControlInput, make_controller
    from nsb_mujoco.core.metrics import error_series, log_metrics
    from nsb_mujoco.core.outer import workspace
    from nsb_mujoco.scenario import SuccessTolerances

    # each counting function called once, as the package calls it, so that it has its signatures
    workspace(5, 2, 1, True)
    controller = make_controller("irpd_smc")
    controller.setup(1, 5, 2, 0.01)
    zeros = np.zeros((1, 5, 2))
    controller(ControlInput(0.0, zeros, zeros, zeros + 1.0, zeros, zeros))
    plug_in = make_controller("test_controllers:SaturatedPD")  # a plug-in's compiled law: base.apply_rows
    plug_in.setup(1, 5, 2, 0.01)
    plug_in(ControlInput(0.0, zeros, zeros, zeros + 1.0, zeros, zeros))
    T, angles = 20, 2 * np.pi * np.arange(5) / 5
    q = np.broadcast_to(np.stack([np.cos(angles), np.sin(angles)], 1), (T, 5, 2)).copy()
    run = dict(t=np.arange(T) * 0.1, q=q, qdot=0 * q, q_d=q, qdot_d=0 * q, tau_cmd=0 * q, tau_applied=0 * q,
               target=np.zeros((T, 2)), obstacles=np.zeros((T, 0, 2)))
    log_metrics(run, R=1.0, d=0.5, l=1.0, order=np.arange(5), ctrlrange=(-1.0, 1.0), dt=0.1, duration=2.0,
                diverged=False, tolerances=SuccessTolerances(0.1, 0.1, 0.1, 0.1), robot_radius=0.1)
    error_series(run, R=1.0, l=1.0, order=np.arange(5))

    functions = package_functions()
    for name, dispatcher in functions.items():
        if name.rsplit(".", 1)[1] in COUNTING:
            assert dispatcher.nopython_signatures, f"{name} was not compiled"
            assert arrays_taken_back(dispatcher) == [], name


@jit
def _borrowed_pair(a):
    return a, a[0]


@jit(nrt=True)
def _counting_caller(n):
    a = np.zeros(n)
    pair = _borrowed_pair(a)
    return pair[1]


def test_the_check_finds_an_array_taken_back():
    """The check above on a counting function that takes an array back from a borrowing one (compiled, never
    called: it would release the array's only reference while it still holds it, and free it twice)."""
    _counting_caller.compile("float64(int64)")
    assert arrays_taken_back(_counting_caller) == [f"_borrowed_pair → {_borrowed_pair.nopython_signatures[0].return_type}"]


def test_a_borrowing_function_that_allocates_does_not_compile():
    @jit
    def allocates(n):
        return np.zeros(n).sum()

    with pytest.raises(Exception, match="zeros"):
        allocates(3)



def test_the_package_compiles_at_its_own_optimisation_level_and_anything_else_at_the_users():
    """core.jit.PACKAGE_OPT while numba compiles a function of the package, the user's NUMBA_OPT (numba's default
    3) for a user's function, also for one compiled inside a package function's compile (a plug-in's law); the
    user's level is back afterwards."""
    import numba
    from numba.core import event

    from nsb_mujoco.core import jit as package_jit

    if package_jit.USER_OPT:
        pytest.skip("NUMBA_OPT is set: the package compiles at the user's level")
    users = numba.config.OPT
    seen = {}

    class Levels(event.Listener):
        def on_start(self, e):
            seen[e.data["dispatcher"].py_func.__name__] = int(numba.config.OPT)

        def on_end(self, e):
            pass

    @numba.njit
    def users_law(x):
        return x + 1.0

    namespace = {"__name__": "nsb_mujoco.fake_module", "users_law": users_law}
    exec("def package_function(x):\n    return users_law(x) * 2.0\n", namespace)
    package_function = numba.njit(namespace["package_function"])
    listener = Levels()
    event.register("numba:compile", listener)
    try:
        assert package_function(1.0) == 4.0
        assert numba.njit(lambda x: x - 1.0)(1.0) == 0.0
    finally:
        event.unregister("numba:compile", listener)
    assert seen == {"package_function": package_jit.PACKAGE_OPT, "users_law": int(users), "<lambda>": int(users)}
    assert numba.config.OPT is users and int(users) != package_jit.PACKAGE_OPT
