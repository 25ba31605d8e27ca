"""dockbench: benchmark landing controllers for a VTOL UAV on a heaving offshore deck.

Importing the package registers the Gymnasium environment ``dockbench/DeckLanding-v0``;
everything heavier (SciPy, control, torch) is imported only by the modules that need it, so
``dockbench --help`` and ``dockbench suites`` stay fast.
"""

from __future__ import annotations

import os as _os
import sys as _sys

__version__ = "0.1.0"

# dockbench's linear algebra is on 2x2..6x6 matrices, where a multithreaded BLAS only adds
# contention: on this 2-core machine under load, scipy.linalg.expm of a 5x5 matrix took
# 8.5 ms with OpenBLAS's default threads and 11 us with one. Ask for one BLAS thread when
# numpy is not loaded yet; the CLI and the harness's workers also pin it at run time
# (threadpoolctl), which works whatever was imported first.
if "numpy" not in _sys.modules:
    for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS"):
        _os.environ.setdefault(_var, "1")


def pin_blas_threads() -> None:
    """Limit BLAS to one thread in this process (see the comment above)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a core dependency
        return
    threadpool_limits(limits=1, user_api="blas")

ENV_ID = "dockbench/DeckLanding-v0"

_API = ("run", "load_run", "Run")


def __getattr__(name: str):
    """``dockbench.run``, ``dockbench.load_run`` and ``dockbench.Run`` (:mod:`dockbench.api`),
    imported on first use so that ``import dockbench`` stays light."""
    if name in _API:
        from dockbench import api

        return getattr(api, name)
    raise AttributeError(f"module 'dockbench' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])


def _register_env() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # pragma: no cover - gymnasium is a core dependency
        return
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="dockbench.env:DeckLandingEnv")


_register_env()
