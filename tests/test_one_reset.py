"""One reset (issue 31, item 3): ``reset(rows=None)`` in the controller protocol, with the protocol of earlier
releases (``reset(batch, n, p, dt)``, ``reset_rows(ids)``) still working with one DeprecationWarning; a vector env's
autoreset puts back exactly the rows whose episodes ended, with a plug-in of either kind."""

import warnings

import numpy as np
import pytest

from nsb_mujoco.core.controllers import ControlInput, make_controller
from nsb_mujoco.envs import EscortVectorEnv
from nsb_mujoco.envs.policies import make as make_policy

SHORT = ["duration=0.03"]


class Integrating:
    """A PD law with an integral of s = ė + e: its per-row state, declared, the protocol's way."""

    name = "integrating"
    calls = []  # the rows of each reset (None: all), of every instance, in order

    def setup(self, batch, n, p, dt):
        self.dt = dt
        self.integral = np.zeros((batch, n, p))

    def reset(self, rows=None):
        Integrating.calls.append(None if rows is None else sorted(np.asarray(rows).tolist()))
        self.integral[slice(None) if rows is None else rows] = 0.0

    @property
    def state(self):
        return {"integral": self.integral}

    def __call__(self, x):
        self.integral += (x.edot + x.e) * self.dt  # ∫ s dt, s = ė + e
        return 8.0 * x.e + 6.0 * x.edot + 0.5 * self.integral


class OldIntegrating:
    """The same law on the protocol of earlier releases: reset(batch, n, p, dt) allocates, reset_rows(ids)."""

    name = "old_integrating"
    calls = []

    def reset(self, batch, n, p, dt):
        OldIntegrating.calls.append(None)
        self.dt = dt
        self.integral = np.zeros((batch, n, p))

    def reset_rows(self, ids):
        OldIntegrating.calls.append(sorted(np.asarray(ids).tolist()))
        self.integral[ids] = 0.0

    def __call__(self, x):
        self.integral += (x.edot + x.e) * self.dt  # ∫ s dt, s = ė + e
        return 8.0 * x.e + 6.0 * x.edot + 0.5 * self.integral


def one_env_ends_first(cls):
    """A velocity-mode vector env of 3 whose inner controller is ``cls``: env 1 starts on an obstacle (its episode
    ends at the first step), the others run on; returns the env's controller after the step at which env 1 restarts,
    and its integral before that step."""
    cls.calls.clear()
    venv = EscortVectorEnv(3, "obstacle_path_2d", action_mode="velocity", inner_controller=f"{__name__}:{cls.__name__}",
                           overrides=SHORT)
    sc = venv.scenario
    q0 = np.stack([sc.initial_positions] * 3)
    q0[1, 0] = sc.obstacle_positions(0.0)[0] + [0.2, 0.0]
    venv.reset(seed=0, options={"initial_positions": q0})
    action = np.full((3, venv.single_action_space.shape[0]), 0.5)  # a velocity: the reference moves away
    _, _, terminated, truncated, _ = venv.step(action)
    assert (terminated | truncated).tolist() == [False, True, False]
    controller = venv.core.loop.controller
    before = controller.integral.copy()
    calls = len(cls.calls)
    obs, reward, terminated, truncated, _ = venv.step(action)  # env 1 restarts, the others step on
    assert venv.split_observation(obs)["time"][:, 0].tolist() == [2 * sc.control_dt, 0.0, 2 * sc.control_dt]
    assert reward[1] == 0.0 and not terminated[1] and not truncated[1]
    return controller, before, cls.calls[calls:]


def test_a_vector_env_resets_exactly_the_rows_that_ended_with_a_controller_of_the_protocol():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # the protocol warns of nothing
        controller, before, calls = one_env_ends_first(Integrating)
    assert calls == [[1]]
    integral = controller.state["integral"]
    assert not integral[1].any()  # env 1 is back at its start
    assert np.abs(before[[0, 2]]).min() > 0  # the others had state, and kept it: one more step added to it
    assert (np.abs(integral[[0, 2]]) > np.abs(before[[0, 2]])).any()


def test_a_vector_env_resets_exactly_the_rows_that_ended_with_a_controller_of_earlier_releases():
    with pytest.warns(DeprecationWarning) as caught:
        controller, before, calls = one_env_ends_first(OldIntegrating)
    deprecations = [w for w in caught if issubclass(w.category, DeprecationWarning)]
    assert len(deprecations) == 1  # one warning, naming the class and the methods to write
    assert "OldIntegrating" in str(deprecations[0].message)
    assert "setup(batch, n, p, dt) and reset(rows=None)" in str(deprecations[0].message)
    assert calls == [[1]]  # through its reset_rows(ids)
    assert not controller.integral[1].any()
    assert np.abs(before[[0, 2]]).min() > 0 and (np.abs(controller.integral[[0, 2]]) > np.abs(before[[0, 2]])).any()


def test_the_same_law_on_either_protocol_gives_the_same_episodes():
    with pytest.warns(DeprecationWarning):
        old = one_env_ends_first(OldIntegrating)[0].integral
    new = one_env_ends_first(Integrating)[0].integral
    np.testing.assert_array_equal(new, old)


@pytest.mark.parametrize("cls", [Integrating, OldIntegrating])
def test_a_policy_resets_the_rows_whose_episodes_start(cls):
    """A force-mode policy of a plug-in on a vector env: the rows whose observation is at t = 0 start over."""
    venv = EscortVectorEnv(3, "obstacle_path_2d", overrides=SHORT)
    sc = venv.scenario
    q0 = np.stack([sc.initial_positions] * 3)
    q0[1, 0] = sc.obstacle_positions(0.0)[0] + [0.2, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        policy = make_policy(f"{__name__}:{cls.__name__}", venv)
        fresh = make_policy(f"{__name__}:{cls.__name__}", venv)
    obs, _ = venv.reset(seed=0, options={"initial_positions": q0})
    cls.calls.clear()
    for _ in range(2):  # the first call sets it up; env 1 ends at step 1 and restarts at step 2
        obs, *_ = venv.step(policy(obs))
    assert venv.split_observation(obs)["time"][:, 0].tolist() == [2 * sc.control_dt, 0.0, 2 * sc.control_dt]
    policy(obs)
    # the rows put back: env 1's alone (None is OldIntegrating's reset(batch, n, p, dt), which allocates: its setup)
    assert [rows for rows in cls.calls if rows is not None] == [[1]]
    fresh(obs[1])  # env 1's first observation, to a policy that never saw another: what row 1 holds now
    integral = policy.controller.integral
    np.testing.assert_array_equal(integral[1], fresh.controller.integral[0])
    assert (np.abs(integral[[0, 2]]) > np.abs(integral[1])).any(axis=(1, 2)).all()  # the others kept theirs


def test_a_built_in_put_back_row_by_row_and_its_old_methods_warn():
    c = make_controller("apd_smc")
    c.setup(3, 2, 2, 1e-3)
    rng = np.random.default_rng(0)
    x = ControlInput(0.0, *(rng.normal(size=(3, 2, 2)) for _ in range(5)))
    for _ in range(3):
        c(x)
    learned = c.state["memory"].copy()
    assert (learned != c.memory_start).all()
    c.reset([0, 2])
    np.testing.assert_array_equal(c.state["memory"][[0, 2]], c.memory_start)
    np.testing.assert_array_equal(c.state["memory"][1], learned[1])
    c.reset()
    np.testing.assert_array_equal(c.state["memory"], c.memory_start)
    with pytest.warns(DeprecationWarning, match=r"APDSMC.reset\(batch, n, p, dt\).*setup"):
        c.reset(4, 2, 2, 1e-3)  # the old allocating reset, still working
    assert c.memory.shape == (4, 2, 1, 2)
    c(x._replace(**{k: np.concatenate([v, v[:1]]) for k, v in x._asdict().items() if k in ("q", "qdot", "q_d",
                                                                                             "qdot_d", "qddot_d")}))
    with pytest.warns(DeprecationWarning, match=r"reset_rows\(ids\).*reset\(rows\)"):
        c.reset_rows([3])
    np.testing.assert_array_equal(c.memory[3], c.memory_start)
    assert (c.memory[0] != c.memory_start).all()


def test_the_documented_controllers_are_of_the_protocol(tmp_path, monkeypatch):
    """README's "Your own controller" and docs/examples/saturated_pd.py's numpy one: setup, reset, state, and no
    DeprecationWarning when the loop runs them."""
    import re
    import shutil
    from pathlib import Path

    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    start = readme.index("`mypkg/mycontrollers.py`:")
    (tmp_path / "readme_controller.py").write_text(re.search(r"```python\n(.*?)```", readme[start:], re.S).group(1))
    shutil.copy(root / "docs" / "examples" / "saturated_pd.py", tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    sc = load_scenario("paper_case1_2d", ["duration=0.01"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        for spec, state in (("readme_controller:SaturatedPD", []), ("saturated_pd:SaturatedPDPython", []),
                            ("saturated_pd:SaturatedPD", ["memory"])):
            c = make_controller(spec)
            assert type(c).__name__ == spec.split(":")[1] and list(c.state) == state  # itself, not an adapter
            traj = simulate(sc, spec, seeds=[0, 1])
            assert (traj.diverged_step < 0).all()
