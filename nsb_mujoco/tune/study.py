"""The study: Optuna's storage holds every trial, so that the same command continues it.

``tune(settings)`` opens (or creates) the study ``{controller}-{objective}`` in ``settings.storage`` (default: the
SQLite file ``study.db`` in the output folder; any Optuna RDB URL, e.g. PostgreSQL, so that several machines
share one study), checks that it was made with the same settings, runs trials until it holds ``settings.trials``
finished ones (a trial cut off by an interrupt is marked failed and not counted; one whose process was killed
is marked failed when the study is next opened on that machine), then checks the best gains on held-out seeds. TPE for one
objective, NSGA-II for two, seeded (a new session's sampler is seeded with the seed plus the trials already
held, so that no trial repeats an earlier one's draws); the first trial of a new study is the default gains.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..errors import ScenarioError
from ..files import process_alive
from .objective import Cases, means, objective_values, reduce, run_cases

HELD_OUT_FIRST_SEED = 1000


@dataclass
class TuneSettings:
    controller: str
    cases: Cases
    space: dict  # name -> GainRange
    trials: int = 50
    objective: str = "score"
    seed: int = 0
    storage: str | None = None
    workers: int = 1
    out: Path = field(default_factory=lambda: Path("tune"))
    executor: str = "local"  # local processes, or Ray tasks (each a worker on the same storage)
    address: str | None = None  # the Ray cluster (None: a local instance)

    @property
    def study_name(self) -> str:
        return f"{self.controller}-{self.objective}"

    @property
    def storage_url(self) -> str:
        return self.storage or f"sqlite:///{(Path(self.out) / 'study.db').resolve()}"

    def record(self) -> dict:
        """What must agree for trials to belong to one study (JSON-able)."""
        return {"controller": self.controller, "objective": self.objective,
                "scenarios": list(self.cases.scenarios), "seeds": self.cases.seeds,
                "duration": self.cases.duration, "overrides": list(self.cases.overrides),
                "space": {k: [v.low, v.high, v.log] for k, v in self.space.items()}}


def optuna_module():
    """Optuna, or a ScenarioError saying how to install it (the optional extra tune)."""
    try:
        import optuna
    except ImportError:
        raise ScenarioError("tune: needs Optuna: pip install -e \".[tune]\" in the repository (or pip install "
                            "optuna)") from None
    return optuna


def _sampler(settings: TuneSettings, offset: int):
    optuna = optuna_module()
    seed = settings.seed + offset
    if settings.objective == "score":
        return optuna.samplers.TPESampler(seed=seed)
    return optuna.samplers.NSGAIISampler(seed=seed)


def open_study(settings: TuneSettings, offset: int = 0):
    """The study in its storage (made if new); ScenarioError if it holds another setting's trials."""
    optuna = optuna_module()
    try:
        storage = optuna.storages.RDBStorage(settings.storage_url)
    except Exception as err:  # a bad URL, a database that cannot be reached
        raise ScenarioError(f"--storage {settings.storage_url}: cannot open ({str(err).splitlines()[0]})") from None
    directions = ["minimize"] if settings.objective == "score" else ["minimize", "minimize"]
    study = optuna.create_study(study_name=settings.study_name, storage=storage, load_if_exists=True,
                                directions=directions)
    record = settings.record()
    held = study.user_attrs.get("settings")
    if held is None:
        study.set_user_attr("settings", record)
        defaults = {name: r.default for name, r in settings.space.items() if r.low <= r.default <= r.high}
        if len(defaults) == len(settings.space):  # the first trial is the default gains: the best is never worse
            study.enqueue_trial(defaults)
    elif held != record:
        differ = sorted(k for k in record if held.get(k) != record[k])
        raise ScenarioError(f"{settings.storage_url}: study {settings.study_name} was made with other settings "
                            f"({', '.join(differ)} differ): use another --out or --storage")
    fail_orphans(study, storage)
    study.sampler = _sampler(settings, offset + len(study.trials))
    return study


def fail_orphans(study, storage) -> None:
    """Mark failed the trials left running by a process of this machine that no longer exists (killed):
    each trial records its host and process at its start. (Optuna's heartbeat would do this for every host,
    but its thread can outlive an interrupted process: a Ctrl-C then left `tune` hanging at exit.)"""
    from optuna.trial import TrialState

    host = socket.gethostname()
    study_id = storage.get_study_id_from_name(study.study_name)
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        pid = trial.user_attrs.get("pid")
        if trial.user_attrs.get("host") == host and isinstance(pid, int) and not process_alive(pid):
            storage.set_trial_state_values(storage.get_trial_id_from_study_id_trial_number(study_id, trial.number),
                                           TrialState.FAIL)


def completed(study) -> list:
    """The study's finished trials (those --trials counts)."""
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def finished(study) -> int:
    return len(completed(study))


def baseline(study, settings: TuneSettings, cases: Cases) -> list[dict]:
    """The default gains' per-scenario means on these cases, computed once and kept in the study."""
    key = f"baseline_seed{cases.first_seed}"
    held = study.user_attrs.get(key)
    if held is None:
        held = means(run_cases(settings.controller, {}, cases))
        study.set_user_attr(key, held)
    return held


class TrialInterrupts:
    """Ctrl-C (SIGINT) during ``study.optimize``, let through only while a trial's runs go (``with
    interrupts.trial():``): one that lands while optuna writes a trial to its storage breaks optuna's
    bookkeeping (its _run_trial then raises UnboundLocalError in place of the interrupt, and the trial stays
    RUNNING), so one that arrives there is held and raised after the trial is stored (``after_trial``, an
    optuna callback), at the next trial's start, or at the end of the ``with`` block. In a thread other than
    the main one signals are left alone."""

    def __init__(self):
        self.in_trial = False
        self.pending = False
        self._previous = None

    def __enter__(self):
        try:
            self._previous = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread
            self._previous = None
        return self

    def __exit__(self, kind, value, traceback):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        if self.pending and kind is None:
            raise KeyboardInterrupt

    def _handler(self, signum, frame):
        if self.in_trial:
            raise KeyboardInterrupt
        self.pending = True

    @contextmanager
    def trial(self):
        self.after_trial()
        self.in_trial = True
        try:
            yield
        finally:
            self.in_trial = False

    def after_trial(self, study=None, trial=None):
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt


def objective_function(settings: TuneSettings, base: list[dict], interrupts: TrialInterrupts):
    def objective(trial):
        trial.set_user_attr("host", socket.gethostname())
        trial.set_user_attr("pid", os.getpid())
        params = {name: trial.suggest_float(name, r.low, r.high, log=r.log) for name, r in settings.space.items()}
        with interrupts.trial():
            measured = means(run_cases(settings.controller, params, settings.cases))
        reduced = reduce(measured, base)
        for key, value in reduced.items():
            trial.set_user_attr(key, value)
        trial.set_user_attr("means", measured)  # per scenario, what the ratios divide (the summary's numbers)
        return objective_values(reduced, settings.objective)
    return objective


def _worker(settings: TuneSettings, index: int) -> None:
    """A worker process: trials until the study holds settings.trials finished ones."""
    optuna = optuna_module()
    study = open_study(settings, offset=1000 * (index + 1))
    base = baseline(study, settings, settings.cases)
    with TrialInterrupts() as interrupts:
        study.optimize(objective_function(settings, base, interrupts), n_trials=settings.trials,
                       callbacks=[optuna.study.MaxTrialsCallback(settings.trials), interrupts.after_trial])


def tune(settings: TuneSettings, progress=None):
    """Run the study to ``settings.trials`` finished trials and the held-out check; returns the study.
    ``progress(done, total, best)`` after each trial (best: the best score so far, None for pareto)."""
    Path(settings.out).mkdir(parents=True, exist_ok=True)
    study = open_study(settings)
    base = baseline(study, settings, settings.cases)

    def report(study_, _trial=None):
        if progress is not None:
            done = finished(study_)
            best = None
            if settings.objective == "score" and done:
                best = study_.best_value
            progress(min(done, settings.trials), settings.trials, best)

    report(study)
    remaining = settings.trials - finished(study)
    if remaining > 0 and settings.executor == "ray":
        _on_ray(settings, study, report)
    elif remaining > 0 and settings.workers <= 1:
        with TrialInterrupts() as interrupts:
            study.optimize(objective_function(settings, base, interrupts), n_trials=remaining,
                           callbacks=[report, interrupts.after_trial])
    elif remaining > 0:
        from ..sim.loop import warm_up

        warm_up()  # the loop compiled (or loaded) once, before forking: the workers inherit it
        context = multiprocessing.get_context("fork")
        workers = [context.Process(target=_worker, args=(settings, k), daemon=True) for k in range(settings.workers)]
        for w in workers:
            w.start()
        try:
            while any(w.is_alive() for w in workers):
                time.sleep(1.0)
                report(study)
        finally:
            for w in workers:
                if w.is_alive():
                    w.terminate()
            for w in workers:
                w.join()
        bad = [w.exitcode for w in workers if w.exitcode not in (0, None)]
        report(study)
        if bad and finished(study) < settings.trials:
            raise ScenarioError(f"tune: {len(bad)} worker(s) stopped (exit status {bad[0]}) before the study held "
                                f"{settings.trials} finished trials; run the same command again to continue")
    held_out(study, settings)
    return study


def _on_ray(settings: TuneSettings, study, report) -> None:
    """settings.workers Ray tasks, each a worker on the study's storage (which every node must reach: a
    database server's URL on a cluster, the SQLite file on one machine)."""
    from ..bench.execute import connect_ray

    ray = connect_ray(settings.address)
    task = ray.remote(_worker)
    pending = [task.remote(settings, k) for k in range(settings.workers)]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
        for ref in ready:
            try:
                ray.get(ref)
            except Exception as err:  # a task failed or its worker died: the others go on
                if not pending and finished(study) < settings.trials:
                    raise ScenarioError(f"tune: a Ray worker failed ({str(err).splitlines()[0]}); run the same "
                                        "command again to continue") from None
        report(study)


def best_trials(study, settings: TuneSettings) -> list:
    """The best trial (score), or the Pareto front ordered by score (pareto)."""
    if settings.objective == "score":
        return [study.best_trial]
    return sorted(study.best_trials, key=lambda t: t.user_attrs["score"])


def held_out(study, settings: TuneSettings) -> dict | None:
    """The best gains and the defaults on held-out seeds (seeds 1000…), where some scenario draws per seed
    (noise, randomize): {trial number: reduced}, kept in the study; None where nothing draws per seed."""
    from ..scenario import load_scenario

    if not any(load_scenario(s, settings.cases.overrides).draws_per_seed for s in settings.cases.scenarios):
        return None
    cases = replace(settings.cases, first_seed=HELD_OUT_FIRST_SEED)
    base = baseline(study, settings, cases)
    out = dict(study.user_attrs.get("held_out", {}))
    for trial in best_trials(study, settings)[:1]:
        key = str(trial.number)
        if key not in out:
            measured = means(run_cases(settings.controller, trial.params, cases))
            out[key] = {**reduce(measured, base), "means": measured}
    study.set_user_attr("held_out", out)
    return out

