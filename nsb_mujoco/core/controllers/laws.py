"""The built-in laws as one compiled function, chosen at run time by a code: one driver for every controller.

Every built-in controller's gains are a record of one type, :data:`LAW_GAINS`: the fields of all the
built-ins' ``Gains`` (a field that two controllers share, such as ``k``, means the same thing in both),
``law``, the code of the law (its index in ``base.LAWS``), and ``dt``. :func:`control_law` picks the
row function by that code, so the closed loop's driver that calls it has one type for every
built-in controller and option, and compiles once per installation. Each law is still written once,
in its controller's file: this module only names which row function each code runs.

A new built-in law is its file (a ``Gains`` and its row function), a line in ``base.LAWS`` and in
the registry (``CONTROLLERS``), and a branch here; a test checks that the three agree.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit
from ..records import records
from .apd_smc import APDSMCGains, apd_smc_axis
from .asmc import ASMCGains, asmc_axis
from .base import (APD_SMC, ASMC, BUILT_IN_LAWS, GIVEN_FORCES, IRPD_SMC, LAWS, PD_SMC, RPD_SMC, adapt_gain,
                   apply_rows, gains_record_type, keep_state, per_axis_law)
from .irpd_smc import IRPDSMCGains, irpd_smc_pd
from .pd_smc import PDSMCGains, pd_smc_axis
from .rbf import network_law
from .rpd_smc import RPDSMCGains, rpd_smc_pd

# each built-in law's options (the forces given from outside have none)
LAW_OPTIONS = {IRPD_SMC: IRPDSMCGains, RPD_SMC: RPDSMCGains, PD_SMC: PDSMCGains, APD_SMC: APDSMCGains,
               ASMC: ASMCGains}


def law_record_type(gains_classes) -> np.dtype:
    """The one record type of the laws whose Gains are ``gains_classes``: ``law`` (the code), every field of each
    one's record (gains_record_type), a shared name once, then ``dt``. Two fields of one name and different kinds
    are refused (a word option in one controller and a number in another would read each other's values)."""
    fields = {"law": np.dtype("i8")}
    for cls in gains_classes:
        kind = gains_record_type(cls)
        for name in kind.names:
            if fields.setdefault(name, kind[name]) != kind[name]:
                raise TypeError(f"{cls.__name__}.{name}: {kind[name]} here, {fields[name]} in another law's Gains")
    dt = fields.pop("dt")
    return np.dtype([*fields.items(), ("dt", dt)], align=True)


LAW_GAINS = law_record_type(LAW_OPTIONS.values())


def given_forces(dt: float) -> np.ndarray:
    """The gains record of the law that writes nothing: τ comes from outside (a controller in Python, a policy)."""
    return records(LAW_GAINS, law=GIVEN_FORCES, dt=float(dt))


@jit
def control_law(gains, table, memory, x, tau, scratch):
    """The built-in law of ``gains.law`` on one batch row (see base's docstring for the arguments)."""
    law = gains.law
    if law == IRPD_SMC:
        network_law(gains, table, memory, x, tau, scratch, irpd_smc_pd)
    elif law == RPD_SMC:
        network_law(gains, table, memory, x, tau, scratch, rpd_smc_pd)
    elif law == PD_SMC:
        per_axis_law(gains, memory, x, tau, pd_smc_axis, keep_state)
    elif law == APD_SMC:
        per_axis_law(gains, memory, x, tau, apd_smc_axis, adapt_gain)
    elif law == ASMC:
        per_axis_law(gains, memory, x, tau, asmc_axis, adapt_gain)
    # GIVEN_FORCES: τ is what was written into it


@jit(nrt=True)
def apply_law(gains, table, memory, e, edot, q_d, qdot_d, qddot_d, target, target_velocity, ctrlrange, tau):
    """control_law for every batch row (apply_rows): a built-in controller called from Python."""
    apply_rows(control_law, gains, table, memory, e, edot, q_d, qdot_d, qddot_d, target, target_velocity, ctrlrange,
               tau)


BUILT_IN_LAWS.update(record=LAW_GAINS, apply=apply_law)  # what a built-in CompiledController takes (see base)
