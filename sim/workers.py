"""What every process-pool worker of a rosebot command does first (the pool's ``initializer``)."""

from __future__ import annotations

import signal
import sys

__all__ = ["init_pool_worker"]


def init_pool_worker() -> None:
    """Return None; make this pool worker ignore Ctrl-C (its driver stops the pool: no worker half-writes a file or
    prints a traceback) and, on Linux, end with its driver (``PR_SET_PDEATHSIG``): a driver killed outright
    leaves no worker running."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # no prctl in this libc: the driver's own handling still holds
            pass
