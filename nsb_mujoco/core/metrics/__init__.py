"""The benchmark's metrics: per-step errors, their sums, and the values of a run.

One batch row at a time, every control step: :func:`step_errors` gives the errors of the true state
against the task (also the env's ``info`` and reward terms), :func:`accumulate` folds the step into
the row's sums (:data:`SUMS`, per robot :data:`ROBOT_SUMS`, the last command), so that the log may
be decimated; :func:`metric_values` turns the sums of a batch into each row's metrics.
:func:`log_metrics` runs the same functions over a logged run.

"Final window": the last 10 s, or the last 20 % of a run shorter than 50 s. Norms are Euclidean per
robot; "max" is over robots. A metric that does not apply (no obstacle, never settled) is ``None``.
A robot removed from the formation (a ``robot_lost`` fault) or with an actuator failed (gain 0 on an axis)
is *disabled*: while it is, it counts in no metric, nor do the ring edges that end or start at it;
``disabled_robots`` lists the robots that ever were, each with the time from which it was (``start_time``);
a run in which every robot was disabled through the final window fails, saying so.

The verdict (:data:`VERDICT_KEYS`): ``success`` is whether the task was done — the final-window means
of the tracking, radius and spacing errors within the scenario's tolerances (``success:``), and the
closest obstacle approach no nearer than ``d − clearance_margin``, with robot avoidance no two robots
nearer than ``d_r − separation_margin``, and with ``final_separation`` none nearer than that in the final
window; ``failure`` names the first
criterion missed with its value, tolerance and robot (``None`` on success). ``settling_time`` uses the
same tolerances on 1 s moving means.

The parts, each importable from here: ``registry.py`` the table (:data:`METRICS`, :class:`Metric`) and what
derives from it; ``sums.py`` the records the fold takes and keeps; ``step.py`` the compiled per-step row
functions; ``values.py`` the end-of-run fold; ``verdicts.py`` the verdict; ``logged.py`` the same over a log.
"""

from __future__ import annotations

from .logged import Motion, error_series, log_metrics
from .registry import (COLLISION_RULES, HIGHER_IS_BETTER, INTEGER_METRICS, LEADERBOARD_METRICS, METRIC_GLOSSARY,
                       METRIC_KEYS, METRIC_UNITS, METRICS, REPORT_METRICS, SWEEP_METRICS, VERDICT_KEYS, Metric)
from .step import accumulate, closest_pair, obstacle_distances, settle_step, step_errors
from .sums import (METRIC_PARAMS, RECENT, ROBOT_SUMS, SETTLING_WINDOW, SUMS, Step, StepErrors, final_window_length,
                   metric_params, settling_steps, start_sums)
from .values import metric_values
from .verdicts import disabled_text, verdict
