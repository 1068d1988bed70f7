"""Progress of a long command on stderr, and the consoles of every command's output.

One reporter for every command that works through many items (``campaign run``, ``study
max-torque``, ``study working-point|protection``, ``ride import`` of many files, the
stability map): on a terminal a Rich bar; when stderr is not a terminal (a pipe, a log file,
a batch job) plain lines ``NAME: 12/64 cases, failed: 0, elapsed 1:23, left about 4:10``, one
at the start, one whenever 5 % more are done or ``LINE_EVERY_S`` have passed, one at the end.

A case may run for minutes, and while one runs nothing returns to the command; so a thread
of this module ("ticker") writes the timed lines (and refreshes the bar). Campaign workers
are forked while it lives, and a fork copies no other thread but every lock as it is: the
ticker writes only while holding ``_WRITING``, which a fork takes first
(``os.register_at_fork``), so no worker starts with stderr or Rich locked halfway through a
line. Between its lines the ticker only sleeps.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rich.console import Console

LINE_EVERY_S = 8.0  # a plain line at least this often [s] (issue: "at least every 10 s")
STEP_FRACTION = 0.05  # and whenever another 5 % of the items are done
TICK_S = 0.5  # how often the ticker looks at the clock [s]
PIPE_WIDTH = 1000  # [columns] the width given to output that is not a terminal: no wrapping

_WRITING = threading.Lock()  # held while the ticker writes, and by a fork (see module doc)
os.register_at_fork(
    before=_WRITING.acquire,
    after_in_parent=_WRITING.release,
    after_in_child=_WRITING.release,
)


def console(stderr: bool = False, min_width: int | None = None) -> Console:
    """The Rich console of a command's output (``stderr`` for messages beside it).

    On a terminal at the terminal's width (at least ``min_width`` columns, for a wide table);
    otherwise (piped, redirected to a file) no line is wrapped and a table has its natural
    width: Rich would assume 80 columns and break result lines there.
    """
    from rich.console import Console

    here = Console(stderr=stderr)
    if not here.is_terminal:
        return Console(stderr=stderr, width=PIPE_WIDTH, soft_wrap=True)
    if min_width is not None and here.width < min_width:
        return Console(stderr=stderr, width=min_width)
    return here


def clock_text(seconds: float) -> str:
    """``seconds`` [s] as ``m:ss`` or ``h:mm:ss``."""
    s = int(round(seconds))
    h, m = divmod(s // 60, 60)
    return f"{h}:{m:02d}:{s % 60:02d}" if h else f"{m}:{s % 60:02d}"


class Progress:
    """The progress of ``label``'s items (``unit``: "cases", "files", "speeds") on stderr.

    Use as a context manager; :meth:`start` with the number of items once it is known,
    :meth:`advance` per finished item, :meth:`say` for a line of its own (a failed case)
    between the progress lines. ``count_failed``: items can fail (cases), their count is
    shown. ``plain`` (default: stderr is not a terminal) chooses the plain lines over the Rich
    bar; ``clock`` [s] and ``write`` are for tests.
    """

    def __init__(
        self,
        label: str,
        unit: str = "cases",
        count_failed: bool = True,
        plain: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
        write: Callable[[str], None] | None = None,
    ) -> None:
        self.label, self.unit, self.clock = label, unit, clock
        self.count_failed = count_failed
        self.err = console(stderr=True)
        self.plain = not self.err.is_terminal if plain is None else plain
        self._write = write or (lambda line: (sys.stderr.write(line + "\n"), sys.stderr.flush()))
        self.total: int | None = None
        self.skipped: int | None = None  # items done before this run: known once started
        self.done = self.failed = 0
        self.t0 = self._last_line = clock()
        self._last_done = 0
        self._bar: Any = None  # a rich.progress.Progress while the bar is shown
        self._task: Any = None
        self._stop = threading.Event()
        self._ticker: threading.Thread | None = None

    # ------------------------------------------------------------------ the caller's side

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self, total: int, skipped: int = 0) -> None:
        """``total`` items to do (``skipped`` of them were done before: said once)."""
        self.total, self.skipped, self.t0 = total, skipped, self.clock()
        if skipped:
            self.say(f"{self.label}: {skipped} {self.unit} already stored: skipped")
        if total == 0:
            return
        if self.plain:
            self._line()
        else:
            self._start_bar()
        self._ticker = threading.Thread(target=self._tick, name="torsim-progress", daemon=True)
        self._ticker.start()

    def advance(self, failed: bool = False) -> None:
        """One more item finished (``failed``: it failed)."""
        with _WRITING:
            self.done += 1
            self.failed += bool(failed)
            if self._bar is not None:
                self._bar.update(self._task, completed=self.done, failed=self.failed)
                self._bar.refresh()
            elif self.plain and self._due(self.clock()):
                self._line()

    def case_finished(self, result: dict) -> None:
        """A campaign runner's ``on_result``: one more case; a failed one also says why, on a
        line of its own (the first line of its error)."""
        failed = result["status"] != "done"
        if failed:
            why = (result.get("error") or "").splitlines()[:1]
            self.say(f"case {result['case_index']} failed: {''.join(why)}")
        self.advance(failed)

    @contextlib.contextmanager
    def writing(self):
        """Hold the ticker while the caller writes lines of its own (to stdout or stderr)."""
        with _WRITING:
            yield

    def say(self, text: str) -> None:
        """One line on stderr, whole (never wrapped), between the progress lines."""
        with _WRITING:
            if self._bar is not None:
                self._bar.console.print(text, soft_wrap=True, markup=False, highlight=False)
            else:
                self._write(text)

    def stored_text(self, of: int) -> str:
        """What is stored, said after an interruption: "N of ``of`` cases are stored; …" (the
        skipped and the finished), or that none was, before the run started."""
        if self.skipped is None:
            return "before any case ran: no case stored by this run"
        return (
            f"{self.skipped + self.done} of {of} {self.unit} are stored; run the campaign again "
            "to finish it"
        )

    def stop(self) -> None:
        """End the ticker and the bar; a last plain line if anything was done since."""
        self._stop.set()
        if self._ticker is not None and self._ticker is not threading.current_thread():
            self._ticker.join()
        self._ticker = None
        with _WRITING:
            if self._bar is not None:
                self._bar.stop()
                self._bar = None
            elif self.plain and self.total and self.done != self._last_done:
                self._line()

    # ------------------------------------------------------------------ inside

    def text(self, now: float | None = None) -> str:
        """The plain progress line: done/total, failed, elapsed and the estimate of the rest."""
        now = self.clock() if now is None else now
        elapsed = now - self.t0
        parts = [f"{self.label}: {self.done}/{self.total} {self.unit}"]
        parts += [f"failed: {self.failed}"] * self.count_failed
        parts.append(f"elapsed {clock_text(elapsed)}")
        if self.total and self.done >= self.total:
            parts.append("finished")
        elif self.done:  # the mean time per item so far, for the items left
            left = elapsed / self.done * ((self.total or 0) - self.done)
            parts.append(f"left about {clock_text(left)}")
        else:
            parts.append("left: estimated after the first")
        return ", ".join(parts)

    def _due(self, now: float) -> bool:
        """A plain line is due: ``LINE_EVERY_S`` since the last, or 5 % more done."""
        step = max(1, int(STEP_FRACTION * (self.total or 0)))
        return now - self._last_line >= LINE_EVERY_S or self.done - self._last_done >= step

    def _line(self) -> None:
        now = self.clock()
        self._write(self.text(now))
        self._last_line, self._last_done = now, self.done

    def _tick(self) -> None:
        while not self._stop.wait(TICK_S):
            with _WRITING:
                if self._stop.is_set():
                    return
                if self._bar is not None:
                    self._bar.refresh()
                elif self.plain and self.clock() - self._last_line >= LINE_EVERY_S:
                    self._line()

    def _start_bar(self) -> None:
        from rich.markup import escape
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )
        from rich.progress import Progress as Bar

        # refreshed by the ticker under _WRITING, not by Rich's own thread (see module doc)
        self._bar = Bar(
            TextColumn(f"[bold]{escape(self.label)}"),
            BarColumn(),
            MofNCompleteColumn(),
            *[TextColumn("failed: {task.fields[failed]}")] * self.count_failed,
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=self.err,
            auto_refresh=False,
        )
        self._task = self._bar.add_task(self.label, total=self.total, failed=0)
        self._bar.start()
        self._bar.refresh()


def run_with_progress(spec, store, progress: Progress | None = None, **options):
    """:func:`torsim.run_campaign` of ``spec`` into ``store`` (``options``: its keywords),
    its progress on stderr: ``progress`` (default: a :class:`Progress` of the campaign's
    name, ended with the run). Returns the runner's report."""
    from torsim.campaigns.runner import run_campaign

    with contextlib.ExitStack() as stack:
        if progress is None:
            progress = stack.enter_context(Progress(spec.name))
        return run_campaign(
            spec, store, on_start=progress.start, on_result=progress.case_finished, **options
        )
