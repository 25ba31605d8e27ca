"""The exceptions dockbench raises on purpose.

Every error a user can cause by a bad file, argument or controller is one of these, with a
message that names the field, says what was received and what is allowed. The CLI turns a
`DockbenchError` into one line on stderr and exit status 2; anything else is a bug.
"""

from __future__ import annotations


class DockbenchError(Exception):
    """Base class of every error dockbench raises deliberately."""


class ConfigError(DockbenchError, ValueError):
    """A suite, threshold file, CLI argument or controller setting is invalid."""


class ControllerNotFoundError(ConfigError, LookupError):
    """A controller id, ``module:attr`` or policy path does not resolve."""


class RunDirectoryError(DockbenchError):
    """A run directory is missing, foreign, corrupt or not writable."""


class UnsafeFileError(DockbenchError):
    """Loading a file would execute code (a pickle) and the user did not opt in."""


class EpisodeTimeoutError(DockbenchError):
    """A controller exceeded the per-episode wall-time limit."""
