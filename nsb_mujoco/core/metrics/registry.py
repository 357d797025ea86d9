"""The metric registry: one :class:`Metric` per metric of a run, in the order every table, file and figure shows
them; the report's columns, results.csv's schema, the figures', the leaderboard's and the tuner's objectives
derive from :data:`METRICS`. The verdict's keys and words are here too."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    """One metric of a run, as every table, file and figure shows it: its key, unit, one-line definition
    (docs/metrics.md says it at length, in this order: a test checks), the direction in which it is better
    (``lower``, ``higher``, or ``""``: a flag), how it is read back from results.csv (``float`` or ``int``), and
    where it appears beside metrics.json and results.csv: a column of report.md's comparison tables
    (``report``), a panel of the sweep figure (``sweep``), a median column of the leaderboard (``leaderboard``).
    A new metric is an entry here and its fold (``accumulate`` and ``metric_values``)."""

    name: str
    unit: str
    doc: str
    better: str = "lower"
    kind: str = "float"
    report: bool = True
    sweep: bool = False
    leaderboard: bool = False


METRICS = (
    Metric("tracking_rms", "m", "RMS over robots and steps of the position tracking error ‖q_d,i − q_i‖"),
    Metric("tracking_final", "m", "worst robot's mean ‖q_d,i − q_i‖ over the final window", sweep=True,
           leaderboard=True),
    Metric("velocity_error_final", "m/s", "worst robot's mean ‖q̇_d,i − q̇_i‖ over the final window"),
    Metric("radius_error_final", "m", "worst robot's mean |‖q_i − q_t‖ − R| over the final window", sweep=True,
           leaderboard=True),
    Metric("spacing_error_final", "m", "worst ring edge's mean |‖q_{k_j} − q_{k_{j−1}}‖ − l| over the final window",
           sweep=True, leaderboard=True),
    Metric("torque_peak", "N", "largest commanded |τ| (may exceed the actuators' ctrlrange)", sweep=True,
           leaderboard=True),
    Metric("torque_applied_peak", "N", "largest |τ| MuJoCo applied (clipped to ctrlrange)"),
    Metric("torque_final", "N", "largest commanded |τ| in the final window"),
    Metric("saturation_fraction", "1", "share of actuator-steps whose command fell outside ctrlrange", sweep=True,
           leaderboard=True),
    Metric("control_variation", "N", "mean |Δτ| per actuator and step (chattering)", sweep=True),
    Metric("obstacle_clearance_min", "m", "closest approach of a robot's centre to an obstacle's centre",
           better="higher", leaderboard=True),
    Metric("safety_violation_time", "s", "time with some robot within d of an obstacle"),
    Metric("robot_separation_min", "m", "closest approach of two robots' centres", better="higher",
           leaderboard=True),
    Metric("robot_separation_final", "m", "closest approach of two robots' centres in the final window",
           better="higher"),
    Metric("collision_time", "s", "first time two working robots' bodies overlapped (centres closer than "
                                  "2 × robots.radius)", better="", report=False),
    Metric("obstacle_collision_time", "s", "first time a working robot's body overlapped an obstacle's (centres "
                                           "closer than the two radii)", better="", report=False),
    Metric("reference_capped_steps", "1", "control steps at which a robot's NSB reference speed was cut to "
                                          "outer.max_reference_speed (a failure of the task)", kind="int",
           report=False),
    Metric("settling_time", "s", "when the 1 s moving means of every robot's errors enter the success tolerances "
                                 "for good"),
    Metric("diverged", "", "the simulation stopped early (non-finite, beyond the divergence bounds, MuJoCo warning)",
           better="", report=False),
)
METRIC_KEYS = tuple(m.name for m in METRICS)
# the verdict, and the pair of robots of the first collision ("i-j", None if none: the words of a failure, not a number)
VERDICT_KEYS = ("success", "failure", "collision_pair")
COLLISION_RULES = ("forbid", "allow")  # success.collisions: bodies that overlap fail the task | robots are points
METRIC_UNITS = {m.name: m.unit for m in METRICS}
METRIC_GLOSSARY = {m.name: m.doc for m in METRICS}
HIGHER_IS_BETTER = frozenset(m.name for m in METRICS if m.better == "higher")  # for "best" marks, "worst" values
REPORT_METRICS = tuple(m.name for m in METRICS if m.report)
SWEEP_METRICS = tuple(m.name for m in METRICS if m.sweep)
LEADERBOARD_METRICS = tuple(m.name for m in METRICS if m.leaderboard)
INTEGER_METRICS = tuple(m.name for m in METRICS if m.kind == "int")
