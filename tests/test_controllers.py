"""Each controller law on hand-computed inputs, the IRPD-SMC bound and the RBF weight update."""

import math

import numpy as np
import pytest
from oracle import controllers as oracle_controllers

from nsb_mujoco.core.controllers import ControlInput, controller_overrides, make_controller
from nsb_mujoco.core.controllers.irpd_smc import IRPDSMCGains, irpd_smc_bound
from nsb_mujoco.core.controllers.base import TrackingRow
from nsb_mujoco.core.controllers.rbf import rbf_features
from nsb_mujoco.errors import ScenarioError

DT = 0.001
CENTRES = [-3, -2, -1, 0, 1, 2, 3]


def one_robot_input(e, edot, q_d=(0.3, -0.4), qdot_d=(0.1, 0.2), qddot_d=(0.0, -0.05)):
    """A (1, 1, 2) input whose errors are e and edot."""
    q_d, qdot_d, qddot_d = (np.array(v, float)[None, None] for v in (q_d, qdot_d, qddot_d))
    q = q_d - np.array(e, float)[None, None]
    qdot = qdot_d - np.array(edot, float)[None, None]
    return ControlInput(0.0, q, qdot, q_d, qdot_d, np.broadcast_to(qddot_d, q.shape).copy())


def hand_phi(x: ControlInput, sigma=25.0):
    X = np.concatenate([x.e, x.edot, x.q_d, x.qdot_d, x.qddot_d], axis=-1)[0, 0]
    return np.array([math.exp(-sum((xk - c) ** 2 for xk in X) / sigma ** 2) for c in CENTRES])


E, EDOT = (0.5, -1.5), (-0.2, 0.7)


def made(name, **options):
    c = make_controller(name, options)
    c.setup(1, 1, 2, DT)
    return c


def test_irpd_smc_first_command_by_hand():
    x = one_robot_input(E, EDOT)
    tau = made("irpd_smc")(x)[0, 0]
    for a in range(2):
        e, ed = E[a], EDOT[a]
        s = ed + 4 * e
        want = 5 * 5.5 * math.atan(0.2 * e) + 6 * 5.5 * math.atan(0.2 * ed) + 1 * math.tanh(s)
        assert tau[a] == pytest.approx(want, rel=1e-12)  # Ŵ(0) = 0: no network term yet


def test_irpd_smc_weight_update_and_network_term():
    x = one_robot_input(E, EDOT)
    c = made("irpd_smc")
    tau0 = c(x)
    s = np.array([EDOT[a] + 4 * E[a] for a in range(2)])
    phi = hand_phi(x)
    want_W = DT * 2.0 * np.outer(phi, s)  # Ŵ̇ = μ Φ sᵀ, explicit Euler from Ŵ(0) = 0
    np.testing.assert_allclose(c.memory[0, 0], want_W, rtol=1e-12)  # the controller's memory: Ŵ per robot
    tau1 = c(x)  # same input: the only change is the network output Ŵᵀ Φ
    np.testing.assert_allclose(tau1 - tau0, (want_W.T @ phi)[None, None], rtol=1e-10)


def test_rbf_features_match_the_definition():
    """Φ_j = exp(−‖X − c_j 1‖²/σ²), X = [e, ė, q_d, q̇_d, q̈_d], computed without forming X − c_j."""
    rng = np.random.default_rng(1)
    e, ed, qd, qdd, qddd = (rng.normal(size=(4, 2)) * 3 for _ in range(5))
    centres = np.array(CENTRES, float)
    phi = np.empty(len(CENTRES))
    target, velocity = np.array([4.0, -2.0]), np.array([0.5, 0.1])
    for i in range(4):
        row = TrackingRow(e, ed, qd, qdd, qddd, target, velocity, -np.inf, np.inf)
        rbf_features(row, i, centres, 25.0, phi)
        X = np.concatenate([e[i], ed[i], qd[i], qdd[i], qddd[i]])
        want = np.exp(-((X[None, :] - centres[:, None]) ** 2).sum(-1) / 625.0)
        np.testing.assert_allclose(phi, want, rtol=1e-12)
        rbf_features(row, i, centres, 25.0, phi, True)  # rbf_input relative: the reference about the target
        X = np.concatenate([e[i], ed[i], qd[i] - target, qdd[i] - velocity, qddd[i]])
        want = np.exp(-((X[None, :] - centres[:, None]) ** 2).sum(-1) / 625.0)
        np.testing.assert_allclose(phi, want, rtol=1e-12)


def test_irpd_smc_command_is_bounded():
    g = IRPDSMCGains()
    rng = np.random.default_rng(0)
    c = make_controller("irpd_smc")
    c.setup(4, 5, 3, DT)
    for _ in range(50):
        q_d = rng.normal(size=(4, 5, 3)) * 1e3
        x = ControlInput(0.0, rng.normal(size=(4, 5, 3)) * 1e3, rng.normal(size=(4, 5, 3)) * 1e3,
                         q_d, rng.normal(size=(4, 5, 3)) * 1e3, np.zeros((4, 5, 3)))
        W = c.memory.copy()  # Ŵ (B, n, v, p) before the step
        phi = oracle_controllers.rbf_features(oracle_controllers.rbf_input(x.e, x.edot, x.q_d, x.qdot_d, x.qddot_d),
                                              CENTRES, 25.0)
        tau = c(x)
        net = np.einsum("bnvp,bnv->bnp", W, phi)
        assert np.all(np.abs(tau) <= irpd_smc_bound(g, net) + 1e-9)
    # with no network output the bound is (k_a + k_b) λ π/2 + k = 96.0 N, below the ±100 N actuators
    assert irpd_smc_bound(g, 0.0) == pytest.approx(11 * 5.5 * math.pi / 2 + 1)


def test_rpd_smc_linear_pd_by_hand():
    tau = made("rpd_smc")(one_robot_input(E, EDOT))[0, 0]
    for a in range(2):
        s = EDOT[a] + 4 * E[a]
        assert tau[a] == pytest.approx(5 * E[a] + 6 * EDOT[a] + 1 * math.tanh(s), rel=1e-12)


def test_pd_smc_by_hand_and_no_memory():
    c = made("pd_smc")
    x = one_robot_input(E, EDOT)
    tau = c(x)[0, 0]
    for a in range(2):
        s = EDOT[a] + 4 * E[a]
        assert tau[a] == pytest.approx(5 * E[a] + 6 * EDOT[a] + 10 * math.tanh(s), rel=1e-12)
    np.testing.assert_array_equal(c(x)[0, 0], tau)


def test_apd_smc_adaptive_gain_by_hand():
    c = made("apd_smc")
    x = one_robot_input(E, EDOT)
    tau0, tau1 = c(x)[0, 0], c(x)[0, 0]
    for a in range(2):
        s = EDOT[a] + 4 * E[a]
        assert tau0[a] == pytest.approx(5 * E[a] + 6 * EDOT[a] + (1 + 0.1) * math.tanh(s), rel=1e-12)
        rho1 = 0.1 + DT * 2 * abs(s)  # ρ̂̇ = μ|s|
        assert tau1[a] == pytest.approx(5 * E[a] + 6 * EDOT[a] + (1 + rho1) * math.tanh(s), rel=1e-12)


def test_asmc_by_hand():
    c = made("asmc")
    x = one_robot_input(E, EDOT)
    tau0, tau1 = c(x)[0, 0], c(x)[0, 0]
    for a in range(2):
        s = EDOT[a] + 4 * E[a]
        assert tau0[a] == pytest.approx(5 * s + 0.1 * math.tanh(s), rel=1e-12)
        assert tau1[a] == pytest.approx(5 * s + (0.1 + DT * 2 * abs(s)) * math.tanh(s), rel=1e-12)


@pytest.mark.parametrize("name", ["irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc"])
def test_sign_switch_option_and_restoring_direction(name):
    x = one_robot_input((0.01, -0.01), (0.0, 0.0))
    tanh_tau = made(name)(x)[0, 0]
    sign_tau = made(name, switch="sign")(x)[0, 0]
    # every law pushes towards the reference: positive force for positive error
    assert tanh_tau[0] > 0 > tanh_tau[1]
    # with sgn the robust term is at full strength for a tiny s, with tanh it is nearly off
    assert abs(sign_tau[0]) > abs(tanh_tau[0])


def test_gain_overrides_reach_the_law_and_bad_options_are_named():
    base = made("pd_smc")(one_robot_input(E, EDOT))
    stronger = made("pd_smc", k_p=7)(one_robot_input(E, EDOT))
    np.testing.assert_allclose(stronger - base, 2 * np.array(E)[None, None], rtol=1e-12)
    opts = controller_overrides("irpd_smc", {"k": 2, "irpd_smc": {"k_a": 4}, "pd_smc": {"k_p": 9}})
    assert opts == {"k": 2, "k_a": 4}
    with pytest.raises(ScenarioError, match=r"controller\.k_z: not an option of irpd_smc"):
        make_controller("irpd_smc", {"k_z": 1})
    with pytest.raises(ScenarioError, match=r"controller\.switch: expected one of tanh, sign"):
        make_controller("asmc", {"switch": "relu"})
    with pytest.raises(ScenarioError, match=r"controller\.k_p: expected a non-negative"):
        make_controller("pd_smc", {"k_p": -1})
    with pytest.raises(ScenarioError, match="valid: irpd_smc, rpd_smc, pd_smc, apd_smc, asmc"):
        make_controller("lqr")


class ProportionalOnly:
    """A user controller: τ = k e, following the documented protocol."""

    name = "p_only"

    state = {}  # no per-row state

    def __init__(self, k=3.0):
        self.k = k

    def setup(self, batch, n, p, dt):
        pass

    def reset(self, rows=None):
        pass

    def __call__(self, x):
        return self.k * x.e


def test_user_controller_by_module_path():
    c = make_controller("test_controllers:ProportionalOnly", {"k": 2.0})
    x = one_robot_input(E, EDOT)
    np.testing.assert_allclose(c(x), 2.0 * x.e)
    with pytest.raises(ScenarioError, match="cannot import"):
        make_controller("no_such_module_xyz:Thing")


def test_every_built_in_controller_is_its_own_law_code_with_its_gains():
    """base.LAWS, the registry and laws.LAW_OPTIONS agree: a controller's law_code names it, its Gains are that
    code's options, and every built-in law is a registered controller."""
    from nsb_mujoco.core.controllers import CONTROLLERS, controller_class
    from nsb_mujoco.core.controllers.base import GIVEN_FORCES, LAWS
    from nsb_mujoco.core.controllers.laws import LAW_GAINS, LAW_OPTIONS

    for name in CONTROLLERS:
        cls = controller_class(name)
        assert cls.built_in() and LAWS[cls.law_code] == name and LAW_OPTIONS[cls.law_code] is cls.Gains
        params = made(name).params
        assert params.dtype == LAW_GAINS and params[0]["law"] == cls.law_code
    assert set(LAWS) - {LAWS[GIVEN_FORCES]} == set(CONTROLLERS)


def test_two_laws_whose_option_of_one_name_differs_in_kind_are_refused():
    from dataclasses import dataclass

    from nsb_mujoco.core.controllers.laws import law_record_type

    @dataclass(frozen=True)
    class Numbered:
        switch: float = 1.0

    @dataclass(frozen=True)
    class Worded:
        switch: str = "tanh"

    assert law_record_type([Numbered, Numbered])["switch"] == np.dtype("f8")
    with pytest.raises(TypeError, match="switch"):
        law_record_type([Numbered, Worded])


from dataclasses import dataclass  # noqa: E402 (the plug-in below is a module-level class, as a user's would be)

from nsb_mujoco.core.controllers import CompiledController  # noqa: E402
from nsb_mujoco.core.jit import jit  # noqa: E402


@dataclass(frozen=True)
class SaturatedPDGains:
    k_p: float = 8.0
    k_d: float = 6.0
    limit: float = 2.0


@jit
def saturated_pd_law(gains, table, memory, x, tau, scratch):
    n, p = x.e.shape
    for i in range(n):
        for a in range(p):
            tau[i, a] = min(max(gains.k_p * x.e[i, a] + gains.k_d * x.edot[i, a], -gains.limit), gains.limit)


class SaturatedPD(CompiledController):
    """A plug-in's compiled law (docs/developing.md's example): its own record type, the Python-controller path."""
    name = "saturated_pd"
    Gains = SaturatedPDGains
    law = saturated_pd_law


class SaturatedPDInPython:
    name = "saturated_pd_python"
    state = {}  # no state

    def setup(self, batch, n, p, dt):
        pass

    def reset(self, rows=None):
        pass

    def __call__(self, x):
        return np.clip(8.0 * x.e + 6.0 * x.edot, -2.0, 2.0)


def test_a_plug_in_compiled_law_keeps_its_record_and_matches_the_same_law_in_python():
    c = make_controller("test_controllers:SaturatedPD", {"limit": 2.0})
    assert not c.built_in()
    c.setup(1, 1, 2, DT)
    assert c.params.dtype.names == ("k_p", "k_d", "limit", "dt")
    x = one_robot_input(E, EDOT)
    np.testing.assert_array_equal(c(x), np.clip(8.0 * x.e + 6.0 * x.edot, -2.0, 2.0))
    assert np.abs(c(x)).max() == 2.0  # the bound is reached on these errors: the law, not a pass-through
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate

    sc = load_scenario("paper_case1_2d", ["duration=0.5"])
    compiled = simulate(sc, "test_controllers:SaturatedPD")
    python = simulate(sc, "test_controllers:SaturatedPDInPython")
    np.testing.assert_array_equal(compiled.tau_cmd, python.tau_cmd)
    np.testing.assert_array_equal(compiled.q, python.q)
    assert np.abs(compiled.tau_cmd).max() == 2.0


def test_a_gains_field_declares_its_own_rules():
    """Positive and word options are the fields' metadata (tunable(positive=True), choice(default, words)), so a
    plug-in's Gains states them as the built-ins do; a word option without its words is refused by name."""
    from nsb_mujoco.core.controllers.base import choice, configure, gains_record_type, tunable

    @dataclass(frozen=True)
    class Rules:
        width: float = tunable(2.0, positive=True)
        offset: float = 0.0
        shape: str = choice("round", ("round", "square"))

    assert configure(Rules, {"offset": 0.0, "shape": "square"}, "mine") == Rules(2.0, 0.0, "square")
    with pytest.raises(ScenarioError, match=r"controller.width: expected a positive finite number"):
        configure(Rules, {"width": 0.0}, "mine")
    with pytest.raises(ScenarioError, match=r"controller.shape: expected one of round, square, got 'oval'"):
        configure(Rules, {"shape": "oval"}, "mine")
    assert gains_record_type(Rules)["shape"] == np.dtype("i8")

    @dataclass(frozen=True)
    class Wordless:
        shape: str = "round"

    with pytest.raises(TypeError, match="'shape'.*choice"):
        gains_record_type(Wordless)
    with pytest.raises(ValueError, match="oval"):
        choice("oval", ("round",))
    for name in ("irpd_smc", "rpd_smc"):  # the built-ins' scale gains: zero refused
        for key in ("sigma",) + (("lam", "kappa") if name == "irpd_smc" else ()):
            with pytest.raises(ScenarioError, match=f"controller.{key}: expected a positive"):
                make_controller(name, {key: 0.0})
