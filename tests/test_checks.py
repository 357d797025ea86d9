"""nsb_mujoco.checks: the one set of checks of a value given from outside (options, keyword arguments)."""

import math

import numpy as np
import pytest

from nsb_mujoco import checks
from nsb_mujoco.errors import ScenarioError


def test_a_number_is_a_real_number_not_a_bool_nor_text():
    assert checks.number("k", 2) == 2.0 and checks.number("k", np.float32(0.5)) == 0.5
    assert checks.number("k", np.int64(3)) == 3.0 and checks.number("k", 0.0) == 0.0
    for bad in (True, "3", None, [1.0], 1 + 2j):
        with pytest.raises(ScenarioError, match=r"^k: expected a number, got "):
            checks.number("k", bad)


def test_bounds_and_the_message_say_what_was_expected():
    with pytest.raises(ScenarioError, match=r"^w: expected a positive finite number, got 0$"):
        checks.number("w", 0, positive=True)
    with pytest.raises(ScenarioError, match=r"^w: expected a non-negative finite number, got -1.5$"):
        checks.number("w", -1.5)
    with pytest.raises(ScenarioError, match=r"^w: expected a non-negative finite number \(at most 10\), got 11$"):
        checks.number("w", 11, limit=10)
    for bad in (math.nan, math.inf, 10 ** 400):
        with pytest.raises(ScenarioError, match="finite number"):
            checks.number("w", bad)
    with pytest.raises(ScenarioError) as err:
        checks.number("w", -10 ** 400)
    assert str(err.value).endswith("...") and len(str(err.value)) < 120  # a huge integer is cut


def test_the_package_checks_its_inputs_here():
    """The controller options, the renderer's and the env's numbers go through checks.number (same words)."""
    from nsb_mujoco.core.controllers import make_controller
    from nsb_mujoco.envs.escort import EscortEnv

    with pytest.raises(ScenarioError, match=r"^controller.k_a: expected a non-negative finite number \(at most 1e\+10\)"):
        make_controller("irpd_smc", {"k_a": -1.0})
    with pytest.raises(ScenarioError, match=r"^velocity_limit: expected a positive finite number, got 0"):
        EscortEnv(scenario="paper_case1_2d", velocity_limit=0)
