"""What a study leaves in the output folder: ``best.yaml`` (variants for ``bench --variants``), ``trials.csv``,
``convergence.png`` (best score against trial) or ``pareto.png`` (tracking against effort, the front marked),
and ``report.md``."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import yaml

from ..files import atomic_write
from .objective import COST_METRICS, reduce, variant
from .study import HELD_OUT_FIRST_SEED, TuneSettings, best_trials, completed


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
    lines += [f"- `{name}`: [{r.low:g}, {r.high:g}]{'' if r.log else ' linear'} (default {r.default:g}, best "
              f"{best.params[name]:.4g})" for name, r in settings.space.items()]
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
              "= 10 (1 − success) + c / (1 + c), c the mean of the three ratios.", ""]
    return "\n".join(lines)

