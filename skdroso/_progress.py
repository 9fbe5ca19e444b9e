"""Progress of long work (members fitted, candidates scored) on stderr.

A tqdm bar where the ``progress`` extra is installed and stderr is a
terminal; elsewhere (a log file, a pipe, CI) plain lines, at most one per
tenth of the work, so that logs stay readable: no carriage returns, no bar
redrawn a hundred times.
"""

import sys
import time


def is_terminal(stream):
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except ValueError:  # a closed stream
        return False


def _tqdm():
    """``tqdm.auto.tqdm``, or None where the ``progress`` extra is not installed."""
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm


class Progress:
    """Count of units of work done out of ``total``, shown as it advances.

    Parameters
    ----------
    total : int
        Units of work.

    description : str
        What is counted, e.g. ``"VotingDrosoEnsemble: members fitted"``.

    enabled : bool, default=True
        False makes every method a no-op.

    stream : file-like, default=None
        Where to write; ``sys.stderr`` (looked up when the object is made)
        when None.

    Examples
    --------
    >>> import io
    >>> from skdroso._progress import Progress
    >>> log = io.StringIO()
    >>> with Progress(4, "members fitted", stream=log) as progress:
    ...     for _ in range(4):
    ...         progress.update()
    >>> print(log.getvalue().splitlines()[-1])
    members fitted: 4/4 (... s)
    """

    def __init__(self, total, description, *, enabled=True, stream=None):
        self.total = int(total)
        self.description = description
        self.enabled = enabled and self.total > 0
        self.stream = sys.stderr if stream is None else stream
        self.done = 0
        self._bar = None
        self._shown_tenth = -1
        self._start = time.perf_counter()
        tqdm = _tqdm() if self.enabled and is_terminal(self.stream) else None
        if tqdm is not None:
            self._bar = tqdm(
                total=self.total, desc=description, file=self.stream, leave=True,
                dynamic_ncols=True,
            )

    def update(self, n=1):
        """Record ``n`` more units done."""
        if not self.enabled:
            return
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
            return
        tenth = 10 * self.done // self.total
        if tenth > self._shown_tenth:
            self._shown_tenth = tenth
            seconds = time.perf_counter() - self._start
            print(
                f"{self.description}: {self.done}/{self.total} ({seconds:.1f} s)",
                file=self.stream, flush=True,
            )

    def close(self):
        """Finish the bar (a no-op for plain lines)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()
        return False
