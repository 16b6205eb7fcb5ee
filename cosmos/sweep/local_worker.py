"""The start of a local cluster's worker process: Ctrl-C is the client's, not the worker's.

A terminal's Ctrl-C goes to every process of its foreground group, the local cluster's worker
processes among them; each would stop with a KeyboardInterrupt and its traceback while the
client is still cancelling the sweep and keeping its rows. Dask runs this module's
:func:`dask_setup` in each worker process as it starts (a worker *preload*), and the worker
ignores SIGINT from then on: the client closes the cluster, and with it the workers.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Ignore SIGINT in this worker process (called by Dask in the worker's main thread)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
