"""Progress of long runs in one of three modes: a tqdm bar, lines, or nothing.

* ``'lines'``: the lines every run has always printed on stderr, at most every ``runs.PROGRESS_SECONDS``
  (``runs.Progress``: ``pi: period 12/40 (30%), mass 0.999981, elapsed 0m31s, ETA 1m12s``); the text is unchanged;
* ``'bar'``: one ``tqdm.auto`` bar on stderr with the same quantities (the period reached of the total, the run's
  own figure such as the mass or the path-steps per second, the elapsed time and the ETA from the rate of this
  process), redrawn at most every ``BAR_SECONDS``; in a notebook ``tqdm.auto`` draws its widget;
* ``'none'``: silent.

A run's ``progress`` argument (``run_pi``, ``run_mc``, ``run_sweep``, ``run_stationary_checked``) is a mode, or
``True`` / ``'auto'`` (``default_mode``: a bar when stderr is a terminal, else lines), or ``False`` / ``None``
(``'none'``). Under a Dask worker or in a worker process a bar becomes lines: a worker's stderr is no terminal that a
person watches, and several bars would overwrite each other. Without tqdm a bar becomes lines, with a warning.

Three reporters, one for each kind of progress: ``period_progress`` (time stepping, counted in steps of the forcing
period, the ``runs.Progress`` interface), ``ItemProgress`` (items done of a known number: the points of a sweep) and
``stage_reporter`` (the named stages of a solve whose length is not known in advance: the stationary solver's pilot,
fine and error-estimate solves).
"""
from __future__ import annotations

import multiprocessing
import sys
import time
import warnings

from taichi_gear.params import ParamError
from taichi_gear.runs import PROGRESS_SECONDS, Progress

__all__ = ["MODES", "BAR_SECONDS", "resolve", "default_mode", "in_worker", "period_progress", "PeriodBar",
           "ItemProgress", "stage_reporter"]

MODES = ("bar", "lines", "none")
BAR_SECONDS = 0.5        # a bar is redrawn at most this often (lines: runs.PROGRESS_SECONDS)

# the bars' layouts: the quantities of the lines ({postfix} is ', <extra>' or empty)
PERIOD_FORMAT = ("{desc}: {percentage:3.0f}%|{bar}| period {n:.4g}/{total:g}{postfix}, elapsed {elapsed}, "
                 "ETA {remaining}")
ITEM_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n}/{total}{postfix}, elapsed {elapsed}, ETA {remaining}"
STAGE_FORMAT = "{desc} (stage {n}, {elapsed} elapsed)"


def in_worker() -> bool:
    """True in a Dask worker (``distributed.get_worker`` answers) or in a child process of ``multiprocessing``."""
    if multiprocessing.parent_process() is not None:
        return True
    if "distributed" not in sys.modules:        # a worker has imported it; importing it here costs a second
        return False
    try:
        from distributed import get_worker  # lazy: see above
        get_worker()
        return True
    except (ImportError, ValueError):
        return False


def _tqdm():
    """``tqdm.auto.tqdm``, or None (with a warning) when tqdm is not installed."""
    try:
        from tqdm.auto import tqdm  # lazy: tqdm.auto probes for Jupyter; only when a bar is drawn
    except ImportError:
        warnings.warn("progress: a bar needs the tqdm package (pip install 'tqdm>=4.66'); printing lines instead",
                      RuntimeWarning, stacklevel=3)
        return None
    return tqdm


def default_mode(stream=None) -> str:
    """'bar' when ``stream`` (default ``sys.stderr``) is a terminal and this is no worker, else 'lines'."""
    s = sys.stderr if stream is None else stream
    try:
        tty = bool(s.isatty())
    except (AttributeError, ValueError):         # no isatty, or a closed stream
        tty = False
    return "bar" if tty and not in_worker() else "lines"


def resolve(progress, stream=None) -> str:
    """The mode ('bar', 'lines' or 'none') of a run's ``progress`` argument.

    Parameters
    ----------
    progress : 'bar', 'lines', 'none', 'auto', True (= 'auto'), False or None (= 'none'); another value counts by
        its truth, as the runs' boolean ``progress`` always did
    stream : the stream the progress goes to (default ``sys.stderr``); 'auto' asks whether it is a terminal

    Returns
    -------
    str
        One of ``MODES``; 'bar' becomes 'lines' in a worker (``in_worker``).
    """
    if isinstance(progress, str):
        if progress == "auto":
            return default_mode(stream)
        if progress in MODES:
            return "lines" if progress == "bar" and in_worker() else progress
        raise ParamError(f"`progress` = {progress!r}; allowed: {', '.join(MODES)}, auto, True or False")
    return default_mode(stream) if progress else "none"      # a bool (or any value, by its truth: as before)


class PeriodBar:
    """The bar of a time-stepped run, with the interface of ``runs.Progress`` (``update``, ``rate``).

    ``total`` and the ``done`` passed to ``update`` count steps, ``steps_per_period`` of them a period; ``start``
    steps were done before this process (a resumed run): the bar starts there, and its ETA uses the rate of the
    steps done here only, as the lines do. The bar closes at the final ``update(total, force=True)``.
    """

    def __init__(self, tqdm, prefix: str, total: int, steps_per_period: int, *, start: int = 0, stream=None,
                 every: float = BAR_SECONDS):
        self.prefix, self.total, self.spp, self.start = prefix, int(total), int(steps_per_period), int(start)
        self.t0 = time.perf_counter()
        self.bar = tqdm(total=self.total / self.spp, initial=self.start / self.spp, desc=prefix, unit="period",
                        file=sys.stderr if stream is None else stream, mininterval=every, smoothing=0,
                        bar_format=PERIOD_FORMAT, dynamic_ncols=True, leave=True)

    def rate(self, done: int) -> float:
        """Steps per second done in this process."""
        el = time.perf_counter() - self.t0
        return (done - self.start) / el if el > 0 else 0.0

    def update(self, done: int, extra: str = "", force: bool = False) -> bool:
        """Move the bar to ``done`` steps with ``extra`` beside it (redrawn when due, or with ``force``); the final
        forced update closes the bar. True when it was drawn."""
        if self.bar is None:
            return False
        bar = self.bar
        bar.set_postfix_str(extra, refresh=False)
        drawn_at = bar.last_print_t
        bar.update(done / self.spp - bar.n)
        if force:
            bar.refresh()
            if done >= self.total:
                bar.close()
                self.bar = None
            return True
        return bar.last_print_t != drawn_at

    def close(self) -> None:
        """Close the bar (a run that stops early); a closed bar ignores further updates."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def period_progress(prefix: str, total: int, steps_per_period: int, *, mode=True, start: int = 0,
                    every: float = PROGRESS_SECONDS, stream=None):
    """The progress reporter of a run of ``total`` steps, ``steps_per_period`` a period, in ``mode`` (``resolve``).

    Returns ``runs.Progress`` (lines every ``every`` seconds; disabled for 'none') or a ``PeriodBar``; both take
    ``update(done, extra, force)`` after each step and ``update(total, extra, force=True)`` at the end.
    """
    mode = resolve(mode, stream)
    tqdm = _tqdm() if mode == "bar" else None
    if tqdm is not None:
        return PeriodBar(tqdm, prefix, total, steps_per_period, start=start, stream=stream)
    return Progress(prefix, total, steps_per_period, enabled=mode != "none", start=start, every=every, stream=stream)


class ItemProgress:
    """Progress over ``total`` items (the points of a sweep) in ``mode`` (``resolve``).

    ``item(text)`` reports one item done: in lines mode the line ``PREFIX: [i/total] text``, in bar mode the bar
    moves on with ``text`` beside it. ``say(text)`` is a line of its own (``PREFIX: text``), printed in both modes
    (above the bar while one is shown); ``close()`` ends the bar. Nothing is printed in mode 'none'.
    """

    def __init__(self, prefix: str, total: int, mode=True, stream=None):
        self.prefix, self.total, self.stream = prefix, int(total), stream
        self.mode = resolve(mode, stream)
        self.done = 0
        self.bar = None
        tqdm = _tqdm() if self.mode == "bar" and self.total > 0 else None
        if self.mode == "bar" and tqdm is None:
            self.mode = "lines"
        if tqdm is not None:
            self.bar = tqdm(total=self.total, desc=prefix, file=self._stream(), mininterval=BAR_SECONDS, smoothing=0,
                            bar_format=ITEM_FORMAT, dynamic_ncols=True, leave=True)

    def _stream(self):
        return sys.stderr if self.stream is None else self.stream

    def say(self, text: str) -> None:
        """A line ``PREFIX: text`` (not in mode 'none')."""
        if self.mode == "none":
            return
        line = f"{self.prefix}: {text}"
        if self.bar is not None:
            self.bar.write(line, file=self._stream())
        else:
            print(line, file=self._stream(), flush=True)

    def item(self, text: str) -> None:
        """One more item done, described by ``text``."""
        self.done += 1
        if self.bar is not None:
            self.bar.set_postfix_str(text, refresh=False)
            self.bar.update(1)
            if self.done >= self.total:
                self.close()
        elif self.mode == "lines":
            print(f"{self.prefix}: [{self.done}/{self.total}] {text}", file=self._stream(), flush=True)

    def close(self) -> None:
        """End the bar (drawn once more with the last item); a no-op without one."""
        if self.bar is not None:
            self.bar.refresh()
            self.bar.close()
            self.bar = None


class _Stages:
    """``stage_reporter``'s callable: each stage message replaces the one before on a single status line."""

    def __init__(self, tqdm, prefix: str, stream=None):
        self.prefix = prefix
        self.bar = tqdm(total=None, desc=prefix, file=sys.stderr if stream is None else stream, bar_format=STAGE_FORMAT,
                        mininterval=0, dynamic_ncols=True, leave=True)

    def __call__(self, text: str) -> None:
        if self.bar is not None:
            self.bar.set_description_str(f"{self.prefix}: {text}", refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class _Say:
    """``stage_reporter``'s callable for a function, lines, or nothing."""

    def __init__(self, fn=None):
        self.fn = fn

    def __call__(self, text: str) -> None:
        if self.fn is not None:
            self.fn(text)

    def close(self) -> None:
        pass


def stage_reporter(progress, prefix: str, stream=None, lines=None):
    """A callable ``say(text)`` that reports the stages of a solve, with ``close()`` for its end.

    Parameters
    ----------
    progress : callable(str) (used as it is; a reporter of this function too), or a mode for ``resolve``: 'lines' prints ``PREFIX: text`` on
        ``stream`` (default stderr), 'bar' shows the latest stage on one status line with the stages so far and the
        elapsed time (redrawn at each stage, not in between), 'none' is silent
    prefix : the name in front of each stage ('stationary')
    lines : callable(str) that prints a line in mode 'lines' instead (a command's own layout), or None
    """
    if isinstance(progress, (_Say, _Stages)):
        return progress               # made by an earlier call (a command's own layout): used as it is
    if callable(progress):
        return _Say(progress)
    mode = resolve(progress, stream)
    tqdm = _tqdm() if mode == "bar" else None
    if tqdm is not None:
        return _Stages(tqdm, prefix, stream)
    if mode == "none":
        return _Say(None)
    if lines is not None:
        return _Say(lines)
    return _Say(lambda s: print(f"{prefix}: {s}", file=sys.stderr if stream is None else stream, flush=True))
