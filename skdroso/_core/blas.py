"""One BLAS thread while skdroso works, safe when threads overlap.

threadpoolctl's ``threadpool_limits`` sets a limit for the whole process (for
OpenBLAS built with pthreads, the usual wheels) and, on exit, restores the
limit it found on entry. Threads that enter and leave it out of order break
that: thread A enters (the process had 8 BLAS threads, now 1), thread B
enters (and records 1), A leaves (8 again, while B still works), B leaves and
"restores" 1, and the whole process keeps one BLAS thread for good.

Here the first thread in sets the limit, the threads after it only count
themselves in, and the last one out restores what the first found. The
setting and the restoring each run in a short-lived thread of their own:
threadpoolctl 3.8 and later let only one living thread change OpenBLAS's
limit (the first that did), so a limit set by thread A and restored by
thread B would otherwise be ignored while A lives. Where the user's own
thread holds that control (an enclosing ``threadpool_limits``), the user's
limit stays in force and this one is a no-op.

Who holds it: the trainer (``training.train_softmax_layer``), a growing
classifier, the ensemble around its threads of members or of query chunks
(once for all of them, so that each thread does not pay the setting), and the
command line around a whole command. Nothing else in skdroso limits BLAS.

The limit is still process-wide while any thread holds it: a thread that
runs its own BLAS work at the same time (outside skdroso) gets one thread
meanwhile, as it would with ``threadpool_limits``.
"""

import threading
from contextlib import contextmanager

from threadpoolctl import threadpool_limits

_lock = threading.Lock()
_holders = 0
_limiter = None


def _in_a_thread_of_its_own(func):
    """``func()`` run by a new thread, which ends before this returns."""
    result = []
    worker = threading.Thread(target=lambda: result.append(func()), name="skdroso-blas")
    worker.start()
    worker.join()
    return result[0] if result else None


@contextmanager
def one_blas_thread():
    """Limit BLAS to one thread until the last overlapping holder leaves.

    Examples
    --------
    >>> from threadpoolctl import threadpool_info
    >>> from skdroso._core.blas import one_blas_thread
    >>> def blas_threads():
    ...     return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    >>> before = blas_threads()
    >>> with one_blas_thread():
    ...     all(n == 1 for n in blas_threads())
    True
    >>> blas_threads() == before
    True
    """
    global _holders, _limiter
    with _lock:
        if _holders == 0:
            _limiter = _in_a_thread_of_its_own(
                lambda: threadpool_limits(limits=1, user_api="blas")
            )
        _holders += 1
    try:
        yield
    finally:
        with _lock:
            _holders -= 1
            if _holders == 0 and _limiter is not None:
                _in_a_thread_of_its_own(_limiter.restore_original_limits)
                _limiter = None
