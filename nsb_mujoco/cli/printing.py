"""What the commands print beyond their own lines: the progress bar of a run, tables that fit in TABLE_WIDTH
columns, and the notice of a compile (:class:`_CompileNotice`)."""

from __future__ import annotations

import sys
import threading
import time

TABLE_WIDTH = 120  # columns a printed table fits in (report.md holds every table whole)


def _progress(quiet: bool):
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=None, unit="step", unit_scale=True, delay=2.0, leave=False, file=sys.stderr)

    def update(done, total):
        bar.total = total
        bar.n = done
        bar.refresh()
    return update, bar.close


def _print_table(table, left: int = 1, width: int | None = TABLE_WIDTH) -> None:
    """Rows of cells, columns aligned: the first ``left`` left-aligned (they name the row), the others
    right-aligned. A table wider than ``width`` characters is printed in parts, one under the other, each with
    the naming columns again and as many of the others as fit."""
    widths = [max(len(str(row[j])) for row in table) for j in range(len(table[0]))]
    for part, columns in enumerate(_table_parts(widths, left, width)):
        if part:
            print()
        for row in table:
            print(("  " + "  ".join(str(row[j]).ljust(widths[j]) if j < left else str(row[j]).rjust(widths[j])
                                    for j in columns)).rstrip())


def _table_parts(widths, left: int, width: int | None) -> list[list[int]]:
    """The columns of each part of a table whose columns are ``widths`` wide (two spaces before each): the naming
    columns (the first ``left``), then the others in order, as many per part as fit in ``width``."""
    naming = list(range(min(left, len(widths))))
    used = sum(widths[j] + 2 for j in naming)
    parts, current, size = [], [], used
    for j in range(len(naming), len(widths)):
        if current and width is not None and size + widths[j] + 2 > width:
            parts.append(naming + current)
            current, size = [], used
        current.append(j)
        size += widths[j] + 2
    return parts + [naming + current] if current or not parts else parts


class _CompileNotice:
    """What a command says while the package compiles (the first run in an installation, or after an update of its
    compiled sources; later runs load the code from numba's cache): a line when the first compile starts (with
    the seconds this installation's last compile of the closed loop took, where one was measured: none the first
    time), then on a terminal a live line, what compiles and the seconds so far, updated in place each second
    (``show``: a progress bar's text instead, for the bench), and a line when the closed loop's driver is
    compiled. The library's own message of that compile (a logging warning, sim.compiles) is held back: the
    command says it. ``close()`` ends the watch (and the live line)."""

    def __init__(self, stream=None, live: bool | None = None, clock=time.perf_counter, tick: float = 1.0):
        import logging

        from ..core.jit import watch_compiles
        from ..sim.compiles import COMPILE_RECORD

        self.stream = sys.stderr if stream is None else stream
        self.live = self.stream.isatty() if live is None else live
        self.clock, self.tick = clock, tick
        self.show = self._in_place
        self.say = lambda text: print(text, file=self.stream, flush=True)
        self.first = None  # when the first compile started
        self.current = None  # (name, when it started, its last compile's seconds here) of the compile under way
        self._shown = False
        self._logger = logging.getLogger("nsb_mujoco")
        self._quiet = lambda record: not hasattr(record, COMPILE_RECORD)  # a logging filter
        self._logger.addFilter(self._quiet)
        self._stop = watch_compiles(self.started, self.ended)
        self._ticker = None
        self._lock = threading.Lock()

    def started(self, name: str) -> None:
        from ..sim.compiles import DRIVER, compile_message, earlier_seconds

        now = self.clock()
        self.current = (name, now, earlier_seconds(name))
        if self.first is None:
            self.first = now
            self.say(compile_message("the closed loop", earlier_seconds(DRIVER)))
        if self.live and self._ticker is None:
            self._done = threading.Event()
            self._ticker = threading.Thread(target=self._run_ticker, name="nsb-mujoco compile notice", daemon=True)
            self._ticker.start()

    def ended(self, name: str, seconds: float) -> None:
        from ..sim.compiles import DRIVER

        self.current = None
        self._clear()
        if name == DRIVER and self.first is not None:
            self.say(f"compiled the closed loop in {self.clock() - self.first:.0f} s")

    def text(self) -> str | None:
        """The live line now: what compiles and for how long so far (None: nothing compiles)."""
        from ..sim.compiles import compile_words

        current = self.current
        if current is None:
            return None
        name, since, last = current
        return (f"compiling {compile_words(name)}: {self.clock() - since:.0f} s"
                + (f" (its last compile here: {last:.0f} s)" if last is not None else ""))

    def update(self) -> None:
        """Show the live line once (the ticker's work, each ``tick`` seconds; nothing off a terminal)."""
        with self._lock:
            text = self.text() if self.live else None
            if text is not None:
                self.show(text)
                self._shown = True

    def _run_ticker(self) -> None:
        while not self._done.wait(self.tick):
            self.update()

    def _in_place(self, text: str) -> None:
        self.stream.write(f"\r{text}\x1b[K")
        self.stream.flush()

    def _clear(self) -> None:
        with self._lock:
            if self._shown:
                self._shown = False
                self.show("")

    def attach(self, show, say) -> None:
        """Give the live line to a progress bar's text (``show``) and the lines to its writer (``say``)."""
        self.show, self.say = show, say

    def close(self) -> None:
        self._stop()
        self._logger.removeFilter(self._quiet)
        if self._ticker is not None:
            self._done.set()
            self._ticker.join()
        self.current = None
        self._clear()
