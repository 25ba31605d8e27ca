"""Controller registry: stable ids -> factories, resolved by name.

Owns: the table of built-in controller ids, discovery of third-party controllers through the
entry-point group ``dockbench.controllers``, ``module:attr`` references given on the command
line, ``ID=PATH`` for a trained policy file, and building a controller in a worker from a
picklable :class:`ControllerSpec`. Does not own: any controller. The core imports no
baseline or agent module: built-ins are named here as ``"module:attr"`` strings and
imported only when a controller is built.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from dockbench.config import closest
from dockbench.errors import ConfigError, ControllerNotFoundError
from dockbench.ids import (
    attribute_id,
    check_controller_id,
    controller_label,
    id_rule,
    is_controller_id,
    suggest_id,
    suggest_name,
)

__all__ = ["ControllerEntry", "ControllerSpec", "available_controllers", "resolve_controller",
           "build_controller", "check_target", "controller_items", "object_spec", "parse_controller_list",
           "ENTRY_POINT_GROUP", "OBJECT_TARGET"]

ENTRY_POINT_GROUP = "dockbench.controllers"
"""The entry-point group through which installed packages register controller ids."""


@dataclass(frozen=True)
class ControllerEntry:
    """A registered controller id."""

    id: str
    """The controller id (grammar in :mod:`dockbench.ids`)."""
    target: str
    """``module:attr`` of a class (instantiated with keyword options) or a factory."""
    kind: str = "user"
    """"baseline", "agent", "oracle" or "user"."""
    summary: str = ""
    """One line describing the controller, for listings."""
    privileged: bool = False
    """The controller is told the exact future deck (a bound, shown but never ranked)."""


_BUILTIN = [
    ControllerEntry("pid", "dockbench.baselines.pid:PIDController", "baseline",
                    "PID on relative height tracking the descent reference"),
    ControllerEntry("lqr", "dockbench.baselines.lqr:LQRController", "baseline",
                    "discrete LQR (python-control dlqr) on height/velocity error, kinematic (alpha-beta) deck-rate observer"),
    ControllerEntry("mpc", "dockbench.baselines.mpc:MPCController", "baseline",
                    "linear MPC on OSQP, deck assumed still over the horizon"),
    ControllerEntry("kf-lqr", "dockbench.baselines.kf_controllers:KFLQRController", "baseline",
                    "LQR on a Kalman (filterpy) estimate of the deck, with deck-acceleration feed-forward"),
    ControllerEntry("kf-mpc", "dockbench.baselines.kf_controllers:KFMPCController", "baseline",
                    "OSQP MPC on the Kalman forecast of the deck over the horizon"),
    ControllerEntry("oracle-mpc", "dockbench.baselines.oracle:OracleMPCController", "oracle",
                    "CasADi MPC that knows the exact future deck (privileged bound)", privileged=True),
    ControllerEntry("dqn", "dockbench.agents.policy:dqn", "agent",
                    "DQN (Mnih 2015), shipped policy, numpy inference"),
    ControllerEntry("double-dqn", "dockbench.agents.policy:double_dqn", "agent",
                    "Double DQN (van Hasselt 2016), shipped policy, numpy inference"),
    ControllerEntry("dueling-dqn", "dockbench.agents.policy:dueling_dqn", "agent",
                    "Dueling DQN (Wang 2016), shipped policy, numpy inference"),
    ControllerEntry("ppo", "dockbench.agents.policy:ppo", "agent",
                    "PPO (Schulman 2017), continuous Gaussian policy, shipped, numpy inference"),
]
BUILTIN = {e.id: e for e in _BUILTIN}
AGENT_IDS = tuple(e.id for e in _BUILTIN if e.kind == "agent")


@dataclass(frozen=True)
class ControllerSpec:
    """What a worker needs to build a controller: picklable, no live objects."""

    id: str
    """The id (or ``ID@STEM`` label) the run records the controller under."""
    target: str
    """``module:attr`` of the class or factory to build, or ``object:...`` for an object."""
    options: tuple[tuple[str, Any], ...] = field(default_factory=tuple)
    """Keyword options passed to the target, as ``(name, value)`` pairs."""
    privileged: bool = False
    """The controller is told the exact future deck."""
    instance: Any = field(default=None, compare=False, repr=False)
    """A controller object (:func:`object_spec`): built as a copy of it, in this process only."""
    trust_model: bool = False
    """``--trust-model`` on this command line: passed to the factory, never stored as an option
    (a run directory records it for provenance only; nothing reads it back from a file)."""

    @property
    def kwargs(self) -> dict[str, Any]:
        """The keyword arguments the target is called with.

        Returns:
            :attr:`options` as a dict, plus ``trust_model=True`` when :attr:`trust_model` is set.
        """
        kwargs = dict(self.options)
        if self.trust_model:
            kwargs["trust_model"] = True
        return kwargs


_WARNED: set[str] = set()  # plugin names already warned about in this process


def available_controllers() -> dict[str, ControllerEntry]:
    """Built-in ids plus those registered by installed packages (entry points).

    A plugin cannot shadow a built-in id; a plugin name that is not a controller id is
    ignored, with one warning on stderr per process.

    Returns:
        Entry per id: the built-ins first, then the plugins' in entry-point order.
    """
    out = dict(BUILTIN)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in out:
            continue  # built-in ids are stable; a plugin cannot shadow them
        source = ep.dist.name if ep.dist else "plugin"
        if not is_controller_id(ep.name):  # reports, stores and threshold files key on the id
            if ep.name in _WARNED:
                continue
            _WARNED.add(ep.name)
            print(f"dockbench: warning: {source} registers controller {ep.name!r}, which is not a controller "
                  f"id ({id_rule(ep.name)}); it is ignored", file=sys.stderr)
            continue
        out[ep.name] = ControllerEntry(ep.name, ep.value, "user", f"from {source}")
    return out


def _import_target(target: str) -> Any:
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise ControllerNotFoundError(f"controller reference must be 'module:attr', got {target!r}")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ControllerNotFoundError(f"cannot import module {module_name!r} for controller "
                                      f"{target!r}: {exc}") from None
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - the module's own code failed at import
        detail = " ".join(str(exc).split())  # one line (a SyntaxError names the file and line)
        detail = detail if len(detail) <= 300 else detail[:300] + "..."
        raise ConfigError(f"module {module_name!r} for controller {target!r} failed to import: "
                          f"{type(exc).__name__}: {detail}") from None
    obj = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ControllerNotFoundError(f"module {module_name!r} has no attribute {attr!r}") from None
    return obj


def resolve_controller(text: str, *, trust_model: bool = False) -> ControllerSpec:
    """Turn one ``--controllers`` item into a :class:`ControllerSpec` (validated).

    Accepts a registered id (``lqr``), ``module:attr`` (a user's class or factory), or
    ``ID=PATH`` (a trained policy for an agent id, or for any id whose factory takes
    ``policy_path``). The spec's id is checked here (grammar in :mod:`dockbench.ids`): a
    class's ``name`` must be a controller id, and one without a name runs as
    :func:`dockbench.ids.attribute_id` of its attribute name (``ppo_paper`` -> ``ppo-paper``);
    ``ID=PATH`` runs as the label ``ID@<file stem>``, and a stem that is not a name is refused
    with a suggested file name.

    Args:
        text: One item of ``--controllers``: ``ID``, ``module:attr`` or ``ID=PATH``.
        trust_model: As ``--trust-model``; recorded on an ``ID=PATH`` spec for its factory.

    Returns:
        The validated spec; nothing is built or instantiated (a ``module:attr`` target is
            imported to check it).

    Raises:
        ControllerNotFoundError: the id, module, attribute or policy file does not resolve,
            or ``module:attr`` names neither a controller class nor a Python function.
        ConfigError: the id or label it gives is not one, or the module fails to import.
    """
    text = text.strip()
    registry = available_controllers()
    if "=" in text:
        cid, _, path = text.partition("=")
        cid = cid.strip()
        if cid not in registry:
            raise _unknown(cid, registry, usage=(
                f" in {text!r}: in ID=PATH, ID is the registered controller the policy file is for "
                "(e.g. ppo=runs/my-ppo/policy.npz; the run names it ID@<file stem>)"))
        p = Path(path.strip())
        if not p.is_file():
            raise ControllerNotFoundError(f"policy file for {cid!r} not found: {p}")
        e = registry[cid]
        opts: tuple[tuple[str, Any], ...] = (("policy_path", str(p.resolve())),)
        label = controller_label(cid, p.stem, f"{cid}=PATH: the stem of policy file {p.name!r} (the run names "
                                 f"the controller {cid}@STEM)",
                                 fix=f"rename the file and its .json, e.g. to {suggest_name(p.stem) + p.suffix!r}")
        return ControllerSpec(label, e.target, opts, _privileged(e), trust_model=trust_model)
    if ":" in text:
        obj = _import_target(text)
        check_target(obj, text)
        name = getattr(obj, "name", None)
        attr = text.rsplit(":", 1)[1]
        if isinstance(name, str):  # reports and threshold files use the id
            cid = check_controller_id(name, f"{text}: name")
        else:  # the attribute name lowercased (ids of earlier runs), or made into an id
            cid = attribute_id(attr)
        return ControllerSpec(cid, text, (), bool(getattr(obj, "privileged", False)))
    if text in registry:
        e = registry[text]
        return ControllerSpec(e.id, e.target, (), _privileged(e))
    raise _unknown(text, registry)


def _privileged(e: ControllerEntry) -> bool:
    """A built-in's flag, or a plugin class's ``privileged`` attribute (as for module:attr):
    a plugin oracle must be told the deck."""
    if e.kind != "user":
        return e.privileged
    return bool(getattr(_import_target(e.target), "privileged", False))


def _unknown(name: str, registry: dict[str, ControllerEntry], *, usage: str = "") -> ControllerNotFoundError:
    """The unknown-id error with the closest registered id; ``usage`` (where the id was
    given) replaces the default hint about module:attr."""
    hint = closest(name, registry)
    extra = f" (did you mean {hint!r}?)" if hint else ""
    if usage:
        return ControllerNotFoundError(f"unknown controller {name!r}{usage}; available: {', '.join(registry)}{extra}")
    return ControllerNotFoundError(
        f"unknown controller {name!r}; available: {', '.join(registry)}{extra}; "
        "or give module:attr of your own controller")


def controller_items(text: str | Sequence[str | ControllerSpec] | None) -> list[str | ControllerSpec]:
    """The items of ``--controllers``, not yet resolved.

    Args:
        text: its comma-separated text (None or "all": every registered id), or a list of
            items (text and :class:`ControllerSpec` objects).

    Returns:
        The items in order, text stripped, empty ones dropped (possibly none).
    """
    if text is None or (isinstance(text, str) and text.strip() == "all"):
        return list(available_controllers())
    parts = text.split(",") if isinstance(text, str) else text
    return [t for t in (p.strip() if isinstance(p, str) else p for p in parts) if t]


def parse_controller_list(text: str | Sequence[str | ControllerSpec] | None, *,
                          trust_model: bool = False) -> list[ControllerSpec]:
    """``--controllers`` -> specs (default: every registered controller). Ids must be unique.

    Args:
        text: the comma-separated text of ``--controllers`` (None or "all": every registered
            id), or a list of its items, where a :class:`ControllerSpec` (an object's,
            :func:`object_spec`) stands for itself.
        trust_model: as ``--trust-model``.

    Returns:
        One spec per item, in the order given.

    Raises:
        ConfigError: an item does not resolve, the list is empty, or an id is named twice.
    """
    items = controller_items(text)
    if not items:
        raise ConfigError("--controllers is empty; give ids like lqr,mpc or 'all'")
    specs = [t if isinstance(t, ControllerSpec) else resolve_controller(t, trust_model=trust_model)
             for t in items]
    seen: set[str] = set()
    for s in specs:
        if s.id in seen:
            raise ConfigError(f"--controllers names {s.id!r} twice")
        seen.add(s.id)
    return specs


def check_target(obj: Any, target: str) -> None:
    """Refuse, before calling it, what cannot be a controller or a controller factory.

    A class must define callable ``reset`` and ``act``; any other target must be a function
    written in Python (``def``), not a builtin or another callable object (``os:system``
    and its like are refused here, so a misnamed reference never runs). What a factory
    returns is checked by :func:`build_controller` after the call.

    Args:
        obj: The imported object a reference names.
        target: The reference (``module:attr``), named in messages.

    Raises:
        ControllerNotFoundError: ``obj`` is neither such a class nor a Python function.
    """
    if inspect.isclass(obj):
        missing = [m for m in ("reset", "act") if not callable(getattr(obj, m, None))]
        if missing:
            raise ControllerNotFoundError(
                f"{target!r} is a class without a callable {missing[0]}(); a controller needs name, "
                "reset(spec) and act(obs) (see dockbench.controller.Controller)")
        return
    if not inspect.isfunction(obj):
        raise ControllerNotFoundError(f"{target!r} is not a class or factory: a controller reference names a "
                                      "class with reset() and act(), or a Python function that returns one")


OBJECT_TARGET = "object:"
"""How a manifest records a controller object: ``object:module:qualname`` of its class (a
record for the reader, never imported)."""


def object_spec(controller: Any) -> ControllerSpec:
    """A spec for a controller object made in this process (a notebook cell, a script).

    Its id is its ``name`` if it has one (checked as an id), else its class name made
    kebab-case (``HoverThenDrop`` -> ``hover-then-drop``). It runs in the process that made
    it (``workers=0``): each process that runs it builds a deep copy, so the object itself is
    never changed by a run. ``privileged = True`` on it gets it the exact deck, as on a class.

    Args:
        controller: An object with callable ``reset`` and ``act`` (and optionally ``name``
            and ``privileged``).

    Returns:
        A spec whose ``instance`` is ``controller`` and whose target is
            ``object:module:qualname`` of its class (:data:`OBJECT_TARGET`).

    Raises:
        ControllerNotFoundError: the object has no callable ``reset`` and ``act``.
        ConfigError: its ``name`` is not a controller id.
    """
    cls = type(controller)
    target = f"{OBJECT_TARGET}{cls.__module__}:{cls.__qualname__}"
    for method in ("reset", "act"):
        if not callable(getattr(controller, method, None)):
            raise ControllerNotFoundError(f"{cls.__qualname__} object has no callable {method}(); a controller "
                                          "needs name, reset(spec) and act(obs) (see dockbench.controller.Controller)")
    name = getattr(controller, "name", None)
    cid = check_controller_id(name, f"{cls.__qualname__} object: name") if isinstance(name, str) \
        else suggest_id(cls.__name__)
    return ControllerSpec(cid, target, (), bool(getattr(controller, "privileged", False)), instance=controller)


def build_controller(spec: ControllerSpec) -> Any:
    """Instantiate the controller a spec names (in whatever process runs it).

    The target is checked (:func:`check_target`) before it is called, and what it built
    after. Specs come only from the registry and the command line (:func:`resolve_controller`),
    never from a file.

    Args:
        spec: The spec to build.

    Returns:
        The controller: a deep copy of ``spec.instance`` if set, else what the target
            builds with ``spec.kwargs`` (a class returned by a factory is instantiated); one
            without a string ``name`` is given ``spec.id`` where it accepts it.

    Raises:
        ControllerNotFoundError: the target is not a controller class or factory, or it
            built an object without callable ``reset``/``act``, or it does not resolve.
        ConfigError: the target's module fails to import.
    """
    if spec.instance is not None:
        return copy.deepcopy(spec.instance)
    obj = _import_target(spec.target)
    check_target(obj, spec.target)
    kwargs = spec.kwargs
    controller = obj(**kwargs) if kwargs else obj()
    if inspect.isclass(controller):  # a factory returned a class
        controller = controller()
    for method in ("reset", "act"):
        if not callable(getattr(controller, method, None)):
            raise ControllerNotFoundError(
                f"{spec.target!r} built an object without a callable {method}(); a controller "
                "needs name, reset(spec) and act(obs) (see dockbench.controller.Controller)")
    if not isinstance(getattr(controller, "name", None), str):
        try:
            controller.name = spec.id
        except AttributeError:
            pass
    return controller
