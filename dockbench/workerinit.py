"""What the worker processes' fork server loads before it forks a worker (see
:func:`dockbench.harness._context`): the harness and the compiled kernels (:func:`dockbench.kernels.warm`).

A worker forked from it starts with them in memory instead of importing numba and loading
the kernels from numba's cache itself (~0.45 s per worker on the 2-core VM, every time a
pool starts or a worker is replaced); a first run after an install compiles them once here
rather than in every worker at once.
"""

import dockbench.harness  # noqa: F401 - loaded for the workers
from dockbench.kernels import warm

try:
    warm()
except Exception:  # noqa: BLE001 - a worker warms again and reports it there
    pass
