"""Progress bars for long work (analyze, cosim --fidelity spice, study, montecarlo, report).

One choice, tqdm: its ``tqdm.auto`` draws a text bar on a terminal and a widget in a notebook.
A bar shows when ``enabled`` is True, or, left to decide (None), when standard error is a
terminal or the code runs in a notebook; piped output stays clean. The command line decides
from ``--quiet`` (never) and ``--progress`` (always), else automatically: :func:`wanted`.
"""
from __future__ import annotations

import os
import sys

__all__ = ["ProgressBar", "progress_bar", "wanted", "in_notebook"]


def in_notebook() -> bool:
    """True inside a Jupyter kernel (where a widget bar replaces the text one)."""
    shell = sys.modules.get("IPython")
    if shell is None:
        return False
    try:
        ip = shell.get_ipython()
    except AttributeError:
        return False
    return ip is not None and type(ip).__name__ == "ZMQInteractiveShell"


def wanted(args=None, enabled: bool | None = None) -> bool:
    """Whether to draw a bar: ``--quiet`` never, ``--progress`` (or PENDULAB_PROGRESS=1) always,
    otherwise on a terminal or in a notebook."""
    if getattr(args, "quiet", False) or enabled is False:
        return False
    if enabled or getattr(args, "progress", False) or os.environ.get("PENDULAB_PROGRESS") == "1":
        return True
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):
        tty = False
    return tty or in_notebook()


class ProgressBar:
    """A context manager around a tqdm bar, or nothing when not wanted.

    ``update(label=None, n=1)`` advances it (``label`` shown after the bar).
    """

    def __init__(self, total: int | None, desc: str, show: bool, unit: str = "it"):
        self._bar = None
        self.count = 0
        if show:
            from tqdm.auto import tqdm

            # every update is drawn: the callers' steps are coarse (a circuit, a sample, 2 % of a run)
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                             dynamic_ncols=True, mininterval=0.0, miniters=1)

    @property
    def shown(self) -> bool:
        return self._bar is not None

    def update(self, label=None, n: int = 1) -> None:
        self.count += n
        if self._bar is not None:
            if label is not None:
                self._bar.set_postfix_str(str(label), refresh=False)
            self._bar.update(n)

    def note(self, message: str) -> None:
        """Show ``message`` after the bar; a message ``"[k/n] ..."`` also moves it to step k - 1 of n."""
        import re

        m = re.match(r"\[(\d+)/(\d+)\]\s*(.*)", message.strip())
        if m:
            self.to(int(m.group(1)) - 1, int(m.group(2)))
            message = m.group(3)
        if self._bar is not None:
            self._bar.set_postfix_str(message.strip()[:60])

    def to(self, done: int, total: int | None = None) -> None:
        """Move the bar to ``done`` of ``total`` steps (a ``(done, total)`` progress callback)."""
        if self._bar is not None:
            if total is not None and self._bar.total != total:
                self._bar.total = total
            self._bar.update(max(0, done - self._bar.n))
        self.count = done

    def __call__(self, *args, **kwargs):
        """As a callback ``progress(done, total)`` or ``progress(label)``: one step."""
        self.update(args[0] if len(args) == 1 else None)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def progress_bar(total: int | None, desc: str, args=None, enabled: bool | None = None,
                 unit: str = "it") -> ProgressBar:
    """A :class:`ProgressBar` of ``total`` steps, shown as :func:`wanted` decides."""
    return ProgressBar(total, desc, wanted(args, enabled), unit)
