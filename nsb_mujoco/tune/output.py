"""What a study leaves in the output folder: ``best.yaml`` (variants for ``bench --variants``), ``trials.csv``,
``convergence.png`` (best score against trial) or ``pareto.png`` (tracking against effort, the front marked),
and ``report.md``."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..core.metrics import METRIC_UNITS
from ..files import atomic_write
from .objective import COST_METRICS, reduce, variant
from .study import HELD_OUT_FIRST_SEED, TuneSettings, best_trials, completed

# a best gain this close to a bound of its range (a share of the range's width, in the searched scale: log or
# linear) sits on that bound: the best may lie beyond it
BOUND_MARGIN = 0.01


@dataclass(frozen=True)
class BoundHit:
    """A best gain that sits on its search range's bound."""

    name: str
    value: float
    bound: float
    side: str  # "lower" or "upper"


def bound_hits(params: dict, space: dict, margin: float = BOUND_MARGIN) -> list[BoundHit]:
    """The gains of ``params`` within ``margin`` of their range's width from one of its bounds (GainRange
    space, in field order)."""
    hits = []
    for name, r in space.items():
        if name not in params:
            continue
        scale = math.log if r.log else float
        low, high, value = scale(r.low), scale(r.high), scale(params[name])
        if value - low <= margin * (high - low):
            hits.append(BoundHit(name, float(params[name]), r.low, "lower"))
        elif high - value <= margin * (high - low):
            hits.append(BoundHit(name, float(params[name]), r.high, "upper"))
    return hits


@dataclass(frozen=True)
class Standing:
    """Gains on one set of seeds: the success rate over scenarios × seeds, each cost metric's mean over the runs
    (None where some run lacks it, or a study of an earlier version did not keep it) and its ratio to the
    default gains' (the mean over scenarios of the per-scenario ratios, as the objective takes it)."""

    gains: str  # "default" or "best (trial N)"
    seeds: str  # "tuning" or "held out (1000…1003)"
    success_rate: float
    means: dict  # metric -> value or None
    ratios: dict  # metric -> ratio


def _run_means(per_scenario) -> dict:
    """Each cost metric's mean over scenarios of its per-scenario means (each scenario runs the same seeds, so
    the mean over the runs); None if a scenario lacks it or nothing was kept."""
    out = {}
    for key in COST_METRICS:
        values = [m.get(key) for m in per_scenario or ()]
        out[key] = float(sum(values) / len(values)) if values and None not in values else None
    return out


def standing_header() -> list[str]:
    return ["gains", "seeds", "success", *[f"{key} [{METRIC_UNITS[key]}]" for key in COST_METRICS]]


def standing_cells(row: Standing) -> list[str]:
    """A standing's cells under standing_header(): each metric's mean, and beside the best's its ratio to the
    default's (×)."""
    cells = [row.gains, row.seeds, f"{row.success_rate:.0%}"]
    for key in COST_METRICS:
        value, ratio = row.means[key], row.ratios[key]
        text = "—" if value is None else f"{value:.3g}"
        cells.append(text if row.gains == "default" else f"{text} ({ratio:.2f}×)")
    return cells


def standings(study, settings: TuneSettings) -> list[Standing]:
    """The default gains and the best, on the tuning seeds and (where a scenario draws per seed) the held-out
    seeds: what `tune` prints and report.md tabulates."""
    best = best_trials(study, settings)[0]
    label = f"best (trial {best.number})"
    base = study.user_attrs[f"baseline_seed{settings.cases.first_seed}"]

    def standing(gains, seeds, reduced, per_scenario):
        return Standing(gains, seeds, reduced["success_rate"], _run_means(per_scenario),
                        {key: reduced[f"{key}_ratio"] for key in COST_METRICS})

    rows = [standing("default", "tuning", reduce(base, base), base),
            standing(label, "tuning", best.user_attrs, best.user_attrs.get("means"))]
    held = study.user_attrs.get("held_out", {}).get(str(best.number))
    held_base = study.user_attrs.get(f"baseline_seed{HELD_OUT_FIRST_SEED}")
    if held is not None and held_base is not None:
        first = HELD_OUT_FIRST_SEED
        seeds = f"held out ({first}…{first + settings.cases.seeds - 1})"
        rows += [standing("default", seeds, reduce(held_base, held_base), held_base),
                 standing(label, seeds, held, held.get("means"))]
    return rows


def _text(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode()))


def best_variants(study, settings: TuneSettings) -> dict:
    """best.yaml's entries: ``{controller}_tuned`` (the best score), and for pareto each front member
    ``{controller}_front_{k}``."""
    base = variant(settings.controller, {}).name
    scenarios = ", ".join(Path(s).stem for s in settings.cases.scenarios)
    front = best_trials(study, settings)
    out = {}
    for k, trial in enumerate(front):
        name = base if k == 0 else f"{base.removesuffix('_tuned')}_front_{k}"
        out[name] = {"controller": settings.controller,
                     "options": {key: float(f"{value:.6g}") for key, value in trial.params.items()},
                     "description": (f"{settings.controller} tuned by nsb-mujoco tune ({settings.objective}, trial "
                                     f"{trial.number} of {len(completed(study))}) on {scenarios}, "
                                     f"{settings.cases.seeds} seeds")}
    return out


def write_outputs(study, settings: TuneSettings) -> dict:
    """Write the four files; returns their paths by name."""
    out = Path(settings.out)
    paths = {"best": out / "best.yaml", "trials": out / "trials.csv", "report": out / "report.md"}
    _text(paths["best"], "# nsb-mujoco tune: run with  nsb-mujoco bench --variants best.yaml --controllers "
                         "NAME,...\n" + yaml.safe_dump(best_variants(study, settings), sort_keys=False))
    _text(paths["trials"], trials_csv(study, settings))
    paths["figure"] = figure(study, settings, out)
    _text(paths["report"], report(study, settings))
    return paths


def trials_csv(study, settings: TuneSettings) -> str:
    names = list(settings.space)
    attrs = ["score", "success_rate", "cost", *[f"{m}_ratio" for m in COST_METRICS], "tracking", "effort"]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["number", "state", *attrs, *names, "duration_s"])
    for t in study.get_trials(deepcopy=False):
        duration = (t.datetime_complete - t.datetime_start).total_seconds() if t.datetime_complete else ""
        writer.writerow([t.number, t.state.name, *[t.user_attrs.get(a, "") for a in attrs],
                         *[t.params.get(n, "") for n in names], duration])
    return buf.getvalue()


def figure(study, settings: TuneSettings, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = completed(study)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    if settings.objective == "score":
        numbers = [t.number for t in trials]
        scores = [t.user_attrs["score"] for t in trials]
        best, running = [], float("inf")
        for value in scores:
            running = min(running, value)
            best.append(running)
        ax.plot(numbers, scores, ".", alpha=0.5, label="trial")
        ax.step(numbers, best, where="post", label="best so far")
        ax.axhline(0.5, ls="--", lw=1, color="k", label="default gains, all succeeding (0.5)")
        ax.set_xlabel("trial")
        ax.set_ylabel("score = 10 (1 − success) + c / (1 + c)")
        ax.set_yscale("symlog", linthresh=1.0)
        path = out / "convergence.png"
    else:
        front = {t.number for t in study.best_trials}
        for group, style in ((False, dict(marker=".", alpha=0.4, ls="none", label="trial")),
                             (True, dict(marker="o", ls="none", color="C3", label="Pareto front"))):
            pts = [(t.user_attrs["tracking"], t.user_attrs["effort"]) for t in trials if (t.number in front) == group]
            if pts:
                ax.plot(*zip(*pts), **style)
        ax.plot([1.0], [1.0], "k*", ms=10, label="default gains")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("tracking (tracking_rms / default's, + 10 (1 − success))")
        ax.set_ylabel("effort (torque_peak, control_variation / default's)")
        path = out / "pareto.png"
    ax.set_title(f"nsb-mujoco tune {settings.controller}: {len(trials)} trials")
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    plt.close(fig)
    return path


def _row(reduced: dict) -> str:
    return (f"{reduced['score']:.4f} | {reduced['success_rate']:.0%} | {reduced['cost']:.3f} | "
            + " | ".join(f"{reduced[f'{m}_ratio']:.3f}" for m in COST_METRICS))


def report(study, settings: TuneSettings) -> str:
    trials = completed(study)
    best = best_trials(study, settings)[0]
    cases = settings.cases
    tuning = study.user_attrs[f"baseline_seed{cases.first_seed}"]
    lines = [f"# nsb-mujoco tune {settings.controller}", "",
             f"Objective `{settings.objective}`, {len(trials)} finished trials "
             f"({len(study.trials) - len(trials)} failed or cut off), sampler seed {settings.seed}; scenarios "
             f"{', '.join(cases.scenarios)}; seeds {cases.first_seed}…{cases.first_seed + cases.seeds - 1} after each "
             f"scenario's own"
             + (f"; duration {cases.duration:g} s" if cases.duration else "") + ".", "",
             "Searched (log scale unless marked):", ""]
    hits = {hit.name: hit for hit in bound_hits(best.params, settings.space)}
    lines += [f"- `{name}`: [{r.low:g}, {r.high:g}]{'' if r.log else ' linear'} (default {r.default:g}, best "
              f"{best.params[name]:.4g}"
              + (f", **at the {hits[name].side} bound**: the best may lie beyond it, widen the range with --space"
                 if name in hits else "") + ")" for name, r in settings.space.items()]
    head = "| gains | seeds | score | success | c | " + " | ".join(f"{m} ratio" for m in COST_METRICS) + " |"
    lines += ["", head, "|" + "---|" * (5 + len(COST_METRICS)),
              f"| default | tuning | {_row(reduce(tuning, tuning))} |",
              f"| best (trial {best.number}) | tuning | {_row(best.user_attrs)} |"]
    held = study.user_attrs.get("held_out", {}).get(str(best.number))
    if held is not None:
        first = HELD_OUT_FIRST_SEED
        lines.append(f"| best (trial {best.number}) | held out ({first}…{first + cases.seeds - 1}) | {_row(held)} |")
        base = study.user_attrs.get(f"baseline_seed{first}")
        if base is not None:
            lines.append(f"| default | held out | {_row(reduce(base, base))} |")
    else:
        lines.append("")
        lines.append("No scenario draws anything per seed: the held-out seeds would repeat the tuning runs.")
    lines += ["", "Ratios are to the default gains on the same scenarios and seeds (1 = as good); score "
              "= 10 (1 − success) + c / (1 + c), c the mean of the three ratios.", "",
              "Means over the runs (scenarios × seeds), and beside the best's its ratio to the default's (the "
              "objective's: the mean over scenarios of each scenario's ratio):", "",
              "| " + " | ".join(standing_header()) + " |", "|" + "---|" * len(standing_header())]
    lines += ["| " + " | ".join(standing_cells(row)) + " |" for row in standings(study, settings)]
    lines.append("")
    return "\n".join(lines)

