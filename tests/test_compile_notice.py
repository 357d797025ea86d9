"""Progress that tells the truth (issue 30, item 1): what a compile says in the command and in Python, and the
bench's bar moving during its first units.

A real compile takes tens of seconds (tests/test_compile_once.py runs one, on an empty cache, and checks the
command's two lines); here numba's compile events are fired by hand, as numba fires them around a compile
(``numba.core.event.trigger_event("numba:compile", ...)``), and the clock is a fake one: nothing depends on
how long anything takes.
"""

import io
import json
import logging
import queue
import time

import pytest

from numba.core import event

from nsb_mujoco import cli
from nsb_mujoco.core import jit
from nsb_mujoco.sim import compiles, drive, stages

DRIVER = "nsb_mujoco.sim.stages.advance"
ADVANCE = getattr(stages.advance, "py_func", stages.advance)  # the driver's Python function
compiling = pytest.mark.skipif(jit.DISABLED, reason="compiles: not under NUMBA_DISABLE_JIT")


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class FakeDispatcher:
    """What numba's compile event carries (the dispatcher, whose py_func names the function)."""

    def __init__(self, function):
        self.py_func = function


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache folder of this test's own: no compile measured in it yet."""
    folder = tmp_path / "nsb-mujoco" / "numba-x-0123"
    folder.mkdir(parents=True)
    monkeypatch.setattr(jit, "CACHE_DIR", str(folder))
    return folder


def compile_of(function):
    """A context in which numba compiles ``function`` (its compile event, start to end)."""
    return event.trigger_event("numba:compile", data={"dispatcher": FakeDispatcher(function)})


def test_without_a_terminal_the_command_says_a_line_at_the_start_and_one_when_the_loop_is_compiled(cache):
    said, clock = io.StringIO(), FakeClock()
    notice = cli._CompileNotice(stream=said, live=False, clock=clock)
    try:
        notice.started(DRIVER)
        clock.now += 21.4
        notice.update()  # no live line off a terminal
        notice.ended(DRIVER, 21.4)
    finally:
        notice.close()
    assert said.getvalue().splitlines() == [
        "compiling the closed loop for first use in this installation (once: later runs load it from the cache)…",
        "compiled the closed loop in 21 s"]


def test_a_compile_measured_here_before_gives_the_estimate_and_only_such_a_compile(cache):
    compiles.record_seconds(DRIVER, 33.25)
    assert json.loads((cache.parent / compiles.TIMES).read_text()) == {DRIVER: 33.25}  # beside the cache folders
    said, clock = io.StringIO(), FakeClock()
    notice = cli._CompileNotice(stream=said, live=True, clock=clock, tick=3600)
    try:
        notice.started(DRIVER)
        clock.now += 12.2
        notice.update()  # what the ticker does each second
        clock.now += 1.0
        notice.update()
        notice.ended(DRIVER, 13.2)
    finally:
        notice.close()
    text = said.getvalue()
    first, rest = text.split("\n", 1)
    assert first == ("compiling the closed loop for first use in this installation (once: later runs load it from the "
                     "cache; its last compile here took 33 s)…")
    # on a terminal: the line in place (carriage return, erase to the end), what compiles and the seconds so far
    assert rest.startswith("\rcompiling the closed loop (sim.stages.advance): 12 s (its last compile here: 33 s)"
                           "\x1b[K\rcompiling the closed loop (sim.stages.advance): 13 s (its last compile here: 33 s)"
                           "\x1b[K\r\x1b[K")  # then erased
    assert rest.endswith("compiled the closed loop in 13 s\n")
    # another function than the driver: no estimate of its own, none borrowed
    notice = cli._CompileNotice(stream=io.StringIO(), live=True, clock=clock, tick=3600)
    try:
        notice.started("nsb_mujoco.core.metrics.something")
        assert notice.text() == "compiling core.metrics.something: 0 s"
    finally:
        notice.close()


def test_a_bench_bar_takes_the_live_line_as_its_text(cache):
    shown, said, clock = [], [], FakeClock()
    notice = cli._CompileNotice(stream=io.StringIO(), live=True, clock=clock, tick=3600)
    notice.attach(shown.append, said.append)
    try:
        notice.started(DRIVER)
        clock.now += 5
        notice.update()
        notice.ended(DRIVER, 5.0)
    finally:
        notice.close()
    assert shown == ["compiling the closed loop (sim.stages.advance): 5 s", ""]  # then the text is cleared
    assert said[-1] == "compiled the closed loop in 5 s"


class Advance:
    """stages.advance as driver() sees it, compiling: its compile event, then an entry point."""

    def __init__(self):
        self.calls = 0

    def compile(self, signature):
        with compile_of(ADVANCE):
            time.sleep(0.01)  # a compile takes some time (any: nothing is compared with it)
        return self.entry

    def entry(self, *args):
        self.calls += 1


@pytest.fixture
def fresh_driver(monkeypatch, cache):
    """A process that has not loaded the driver yet, with a driver that compiles (fake: at once)."""
    fake = Advance()
    monkeypatch.setattr(drive, "_DRIVER", [])
    monkeypatch.setattr(stages, "advance", fake)
    return fake


def compile_records(caplog):
    return [r for r in caplog.records if r.name == "nsb_mujoco" and hasattr(r, compiles.COMPILE_RECORD)]


@compiling
def test_python_says_once_as_a_logging_warning_when_the_first_call_compiles(fresh_driver, caplog, monkeypatch):
    with caplog.at_level(logging.WARNING, logger="nsb_mujoco"):
        drive.driver(1, 2.0)
        drive.driver(1, 2.0)  # loaded: nothing more said
    records = compile_records(caplog)
    assert len(records) == 1 and records[0].levelno == logging.WARNING
    assert records[0].getMessage() == (
        "compiling the closed loop (sim.stages.advance) for first use in this installation (once: later runs load it "
        "from the cache)…")
    assert fresh_driver.calls == 2
    assert compiles.earlier_seconds(DRIVER) is not None  # measured and kept for the next compile's message
    # the next compile here (after an update of the sources, say) says how long the last one took
    monkeypatch.setattr(drive, "_DRIVER", [])
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="nsb_mujoco"):
        drive.driver(1, 2.0)
    assert "; its last compile here took " in compile_records(caplog)[0].getMessage()


@compiling
def test_the_message_is_silenced_by_the_logging_module_and_held_back_while_the_command_speaks(fresh_driver, caplog,
                                                                                              monkeypatch):
    logger = logging.getLogger("nsb_mujoco")
    logger.setLevel(logging.ERROR)  # a program that wants no warnings of the package
    try:
        with caplog.at_level(logging.WARNING):
            drive.driver(1, 2.0)
    finally:
        logger.setLevel(logging.NOTSET)
    assert compile_records(caplog) == []
    monkeypatch.setattr(drive, "_DRIVER", [])
    said = io.StringIO()
    notice = cli._CompileNotice(stream=said, live=False)
    try:
        with caplog.at_level(logging.WARNING):
            drive.driver(1, 2.0)
    finally:
        notice.close()
    assert compile_records(caplog) == []  # the command said it instead
    assert said.getvalue().startswith("compiling the closed loop for first use")
    assert said.getvalue().splitlines()[-1].startswith("compiled the closed loop in ")
    assert logger.filters == []  # the command's filter is gone with it


@compiling
def test_a_load_from_the_cache_says_nothing(monkeypatch, caplog, cache):
    class Loaded(Advance):
        def compile(self, signature):  # numba's cache hit: no compile event
            return self.entry

    monkeypatch.setattr(drive, "_DRIVER", [])
    monkeypatch.setattr(stages, "advance", Loaded())
    with caplog.at_level(logging.DEBUG):
        drive.driver(1, 2.0)
    assert compile_records(caplog) == []
    assert compiles.earlier_seconds(DRIVER) is None


def test_an_unreadable_or_odd_record_of_times_gives_no_estimate(cache):
    path = cache.parent / compiles.TIMES
    for text in ("not json", "[1, 2]", json.dumps({DRIVER: "fast"}), json.dumps({DRIVER: -3}),
                 json.dumps({DRIVER: True})):
        path.write_text(text)
        assert compiles.earlier_seconds(DRIVER) is None
    compiles.record_seconds(DRIVER, 4.0)  # replaces what it cannot read
    assert compiles.earlier_seconds(DRIVER) == 4.0


# ---------------------------------------------------------------- the bench's bar

def test_the_bench_reports_its_first_units_steps_before_any_unit_finishes(tmp_path):
    from nsb_mujoco.bench import plan, run_bench

    units = plan(["paper_case1_2d"], "pd_smc,asmc", seeds=1, duration=10.0)  # 10,000 steps: three chunks each
    calls = []
    run_bench(units, tmp_path / "b", workers=1, figures=False, progress=lambda d, t, u: calls.append((d, t, u)),
              step_progress=lambda d, t: calls.append((d, t, None)))
    assert calls[0] == (0, 2, None)  # the bar's length from the start
    first_finish = next(i for i, (_, _, u) in enumerate(calls) if u is not None)
    moving = [d for d, _, u in calls[:first_finish] if u is None and 0 < d < 1]
    assert len(moving) >= 2 and moving == sorted(moving)  # it moves during the first unit, forward
    done = [(d, t) for d, t, u in calls if u is not None]
    assert done == [(1, 2), (2, 2)]
    second = [d for d, _, u in calls[first_finish + 1:] if u is None]
    assert second and all(1 <= d <= 2 for d in second)  # finished units plus the share of the one under way


def test_a_pool_worker_says_the_share_of_its_steps_done_as_it_goes(monkeypatch):
    from nsb_mujoco.bench import execute, plan

    said = queue.SimpleQueue()
    monkeypatch.setattr(execute, "_starts", said)
    monkeypatch.setattr(execute, "STEP_REPORTS", 0.0)  # every chunk (a worker reports every 0.5 s at most)
    monkeypatch.setattr(execute, "_in_worker", False)
    units = plan(["paper_case1_2d"], "pd_smc", seeds=1, duration=10.0)
    results = execute.worker_run_units(units, False, None, None, False, tag=7)
    assert results[0].rows[0]["status"] == "ok"
    messages = []
    while not said.empty():
        messages.append(said.get())
    assert messages[0][0] == 7 and messages[0][2] is None  # it began
    shares = [share for tag, _, share in messages[1:]]
    assert all(tag == 7 for tag, _, _ in messages)
    assert len(shares) >= 2 and shares == sorted(shares) and all(0 < s < 1 for s in shares)
