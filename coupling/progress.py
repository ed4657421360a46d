"""What a run shows on the terminal, and the log that keeps everything: ``OUT/logs/run.log``.

* :class:`Console`: one line per load step (on a terminal with a live bar of the run's progress under it), the
  Newton iterations and the other details in the log only (on the terminal too with ``verbose``), RVE
  preparation shown by stage, a final summary.  Rank 0 shows; the other ranks' consoles are silent.
* The libraries' chatter (the C compiler's command lines of dolfinx's form compilation, which distutils logs at
  INFO level through the root logger) goes to the log, with one line on the terminal the first time forms are
  compiled; warnings and errors still reach the terminal (:func:`install_library_log`).
"""
import logging
import os
import sys
import time

_console = None  # the run's Console (see current)


def current():
    """The Console of the run in progress, or a plain one (terminal only) outside a run."""
    global _console
    if _console is None:
        _console = Console()
    return _console


class Console:
    """The terminal and the log file ``path`` (None: terminal only) of a run; ``verbose``: the details (Newton
    iterations, checkpoints) on the terminal too.  ``rank`` other than 0: silent (the log is rank 0's)."""

    def __init__(self, path=None, verbose=False, rank=0, stream=None):
        self.stream = stream or sys.stdout
        self.verbose, self.quiet = verbose, rank != 0
        self.tty = (not self.quiet) and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.file = open(path, "a", buffering=1) if path and not self.quiet else None
        self.bar, self._preparing = None, None

    def activate(self):
        """Make this the run's console (for the RVE preparation, the libraries' log); returns it."""
        global _console
        _console = self
        return self

    # -- lines ------------------------------------------------------------------------------------
    def _file(self, text):
        if self.file is not None:
            self.file.write(f"{time.strftime('%H:%M:%S')} {text}\n")

    def _show(self, text):
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def info(self, text, **_):
        """A line for the terminal and the log."""
        self._file(text)
        self._show(text)

    def warning(self, text):
        """A line for the terminal's stderr and the log (a worker restarted, jobs run again)."""
        self._file(text)
        if not self.quiet:
            if self.bar is not None:
                self.bar.clear()
            print(text, file=sys.stderr, flush=True)
            if self.bar is not None:
                self.bar.refresh()

    def detail(self, *parts, **_):
        """A line for the log (and the terminal with ``verbose``): Newton iterations, checkpoints, set-up.
        Called like print (the Newton loop's ``log``)."""
        text = " ".join(str(p) for p in parts)
        self._file(text)
        if self.verbose:
            self._show(text)

    # -- the load steps ---------------------------------------------------------------------------
    def start_steps(self, done):
        """The load steps begin, ``done`` (0 to 1) of the run already done (a resume): on a terminal, the bar."""
        if self.tty and not self.verbose:
            from tqdm import tqdm
            self.bar = tqdm(total=1000, initial=int(1000 * done), file=self.stream, leave=False, dynamic_ncols=True,
                            bar_format="{desc} {percentage:3.0f}% |{bar}| {elapsed} elapsed, about {remaining} left")

    def step(self, text, done, postfix=""):
        """Load step line ``text`` (the one line a step shows), the run ``done`` (0 to 1) after it."""
        self.info(text)
        if self.bar is not None:
            self.bar.set_description_str(postfix, refresh=False)
            self.bar.update(max(int(1000 * done) - self.bar.n, 0))

    def end_steps(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    # -- RVE preparation --------------------------------------------------------------------------
    def preparing(self, what, update=None):
        """RVE preparation of ``what`` (e.g. "400-disc RVE at 100 kPa, seed 1"): ``update`` (a dict from
        ``yade_rve prepare``'s PROGRESS lines: stage, iterations, mean stress and target (Pa), unbalanced force
        ratio, seconds) or None when it starts.  A terminal shows an updating line; a pipe a line per stage."""
        if update is None:
            self._preparing = dict(what=what, stage=None, t0=time.perf_counter())
            self.info(f"preparing the {what} (once; kept in the RVE cache)")
            return
        state = self._preparing or dict(what=what, stage=None, t0=time.perf_counter())
        self._preparing = state
        unbalanced = update.get("unbalanced", float("nan"))
        text = (f"  {update.get('stage', '?')}: {update.get('iterations', 0)} DEM steps, mean stress "
                f"{(max(update.get('stress', 0.0), 0.0) + 0.0) / 1e3:.1f} of {update.get('target', float('nan')) / 1e3:.1f} kPa, "
                + (f"unbalanced force {unbalanced:.3f}, " if unbalanced == unbalanced else "no contacts yet, ")
                + f"{update.get('seconds', 0.0):.0f} s")
        self._file(text)
        if self.quiet:
            return
        if self.tty:
            print("\r" + text[: 200].ljust(100), end="", file=self.stream, flush=True)
        elif update.get("stage") != state["stage"]:
            print(text, file=self.stream, flush=True)
        state["stage"] = update.get("stage")

    def prepared(self, seconds):
        """The preparation started by :meth:`preparing` ended after ``seconds``."""
        if self.tty and not self.quiet:
            print("\r" + " " * 100 + "\r", end="", file=self.stream, flush=True)
        if self._preparing is not None:
            self.info(f"  prepared in {seconds:.0f} s")
        self._preparing = None

    def close(self):
        self.end_steps()
        if self.file is not None:
            self.file.close()
            self.file = None


# -- the libraries' log -------------------------------------------------------------------------------
COMPILERS = ("gcc", "cc ", "c++", "x86_64-linux-gnu-", "aarch64-linux-gnu-", "clang")


class LibraryLog(logging.Handler):
    """The root logger's handler: INFO and below to the run's log (the compiler's commands among them; the
    first one also as one line on the terminal), WARNING and above to the terminal's stderr and the log."""

    def __init__(self):
        super().__init__(logging.NOTSET)
        self.compiling_said = False

    def emit(self, record):
        try:
            text = f"{record.levelname}:{record.name}:{record.getMessage()}"
        except Exception:  # a record that cannot be formatted is not worth a failing run
            return
        console = current()
        console._file(text)
        if record.levelno >= logging.WARNING:
            print(text, file=sys.stderr, flush=True)
        elif not self.compiling_said and any(c in record.getMessage()[:80] for c in COMPILERS):
            self.compiling_said = True
            where = " (the compiler's output in logs/run.log)" if console.file is not None else ""
            console.info(f"compiling the FEM forms, once for this problem{where}")


def install_library_log():
    """Route the root logger through :class:`LibraryLog` (once), before dolfinx's form compiler sets up its own
    stderr handler (``logging.basicConfig``, which does nothing once the root logger has a handler)."""
    root = logging.getLogger()
    if not any(isinstance(h, LibraryLog) for h in root.handlers):
        for h in list(root.handlers):
            if isinstance(h, logging.StreamHandler) and getattr(h, "stream", None) in (sys.stderr, sys.stdout):
                root.removeHandler(h)
        root.addHandler(LibraryLog())


def log_path(out):
    """The run's log file in output folder ``out``."""
    return os.path.join(out, "logs", "run.log")
