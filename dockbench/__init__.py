"""dockbench: benchmark landing controllers for a VTOL UAV on a heaving offshore deck.

Importing the package registers the Gymnasium environment ``dockbench/DeckLanding-v0``;
everything heavier (SciPy, control, torch) is imported only by the modules that need it, so
``dockbench --help`` and ``dockbench suites`` stay fast.
"""

from __future__ import annotations

__version__ = "0.1.0"

ENV_ID = "dockbench/DeckLanding-v0"


def _register_env() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # pragma: no cover - gymnasium is a core dependency
        return
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="dockbench.env:DeckLandingEnv")


_register_env()
