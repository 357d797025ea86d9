"""A controller of your own: a saturated PD law, compiled (SaturatedPD) and in plain numpy (SaturatedPDPython).

Copy this file into any folder; from that folder, ``PYTHONPATH=. nsb-mujoco ...`` (docs/developing.md,
"Adding a controller").
"""

from dataclasses import dataclass

import numpy as np

from nsb_mujoco.core.controllers import CompiledController, GainsController
from nsb_mujoco.core.controllers.base import fixed, tunable
from nsb_mujoco.core.jit import jit


@dataclass(frozen=True)
class SaturatedPDGains:
    """The options (``--set controller.k_p=10``, a variant's ``options``); ``nsb-mujoco tune`` searches k_p and k_d
    in their ranges (log scale) and leaves limit alone."""

    k_p: float = tunable(8.0, range=(1.0, 50.0))
    k_d: float = tunable(6.0, range=(0.5, 30.0))
    limit: float = fixed(50.0)  # N


@jit
def saturated_pd_law(gains, table, memory, x, tau, scratch):
    """One batch row: x the row's errors and reference, (n, p) arrays (e, edot, q_d, ...); writes tau (n, p), N.
    Compiled code allocates nothing: per-row room is ``scratch``, adapting state ``memory``."""
    n, p = x.e.shape
    for i in range(n):
        for a in range(p):
            u = gains.k_p * x.e[i, a] + gains.k_d * x.edot[i, a]
            tau[i, a] = min(max(u, -gains.limit), gains.limit)


class SaturatedPD(CompiledController):
    """The law compiled (on first use in each process, for its own gains record made from Gains)."""

    name = "saturated_pd"
    Gains = SaturatedPDGains
    law = saturated_pd_law


class SaturatedPDPython(GainsController):
    """The same law in plain numpy, on the whole batch: x.e, x.edot (B, n, p); returns (B, n, p)."""

    name = "saturated_pd_python"
    Gains = SaturatedPDGains

    state = {}  # the per-row state that reset puts back, by name (arrays (batch, ...)): this law has none

    def setup(self, batch, n, p, dt):
        pass  # allocate the state of batch rows here, at its start: e.g. self.integral = np.zeros((batch, n, p))

    def reset(self, rows=None):
        pass  # put batch rows `rows` (None: every row) back to their start: e.g. self.integral[rows] = 0.0

    def __call__(self, x):
        g = self.gains
        return np.clip(g.k_p * x.e + g.k_d * x.edot, -g.limit, g.limit)
