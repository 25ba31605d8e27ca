"""What the worker processes' fork server loads before it forks a worker (see
:func:`dockbench.harness._context`): the harness and the compiled kernels (:func:`dockbench.kernels.warm`).

A worker forked from it starts with them in memory instead of importing numba and loading
the kernels from numba's cache itself (~0.45 s per worker on the 2-core VM, every time a
pool starts or a worker is replaced); a first run after an install compiles them once here
rather than in every worker at once.

What the server then holds is every worker's to share, so it is moved out of the cyclic
collector's sight (``gc.freeze()`` before the forks, as Python's ``gc`` documentation advises):
a worker's collections -- ``harness._spare_from_collector`` runs one as it starts -- neither
walk the ~130 000 objects of these imports nor write to their headers, which would copy
every page holding one (``benchmarks/bench_gc.py`` measures what the collector costs).

The server and every process it forks are deaf to SIGINT from the start
(:func:`dockbench.harness.ignore_sigint`): Ctrl-C reaches the whole process group, and it is
the driver's to handle.
"""

import gc
import signal

signal.signal(signal.SIGINT, signal.SIG_IGN)  # at once: Ctrl-C while the server loads is the driver's

import dockbench.harness  # noqa: E402 - loaded for the workers
from dockbench.kernels import warm  # noqa: E402

dockbench.harness.ignore_sigint()  # blocked too, in the server and so in every process it forks

try:
    warm()
except Exception:  # noqa: BLE001 - a worker warms again and reports it there
    pass

gc.collect()
gc.freeze()
