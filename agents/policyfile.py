"""Policy files: weights in ``.npz`` (never pickled) plus JSON metadata; pickles refused.

Owns: writing and reading the exported policy that ``dockbench train`` produces and the
package ships -- ``NAME.npz`` (float32 arrays, read with ``allow_pickle=False``) beside
``NAME.json`` (agent, preset, seed, timesteps, observation mode and scaling, action mapping,
the producing command, training curves, the weights' SHA-256) -- and the safety rule: a
stable-baselines3 ``.zip`` is a pickle (loading it can run arbitrary code), so it is refused
with :class:`~dockbench.errors.UnsafeFileError` unless the caller passes ``trust_model=True``
(``--trust-model``). Does not own: running the network (``dockbench.agents.network``) or
producing the arrays (``dockbench.agents.export``).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dockbench.agents.network import NumpyNetwork
from dockbench.agents.spaces import ActionMapping, ObservationScaling
from dockbench.config import describe_value
from dockbench.errors import ConfigError, ControllerNotFoundError, UnsafeFileError
from dockbench.features import OBSERVATION_MODES
from dockbench.safeio import limit_bytes, load_json, read_limited, too_large

__all__ = ["PolicyFile", "write_policy", "read_policy", "FORMAT", "FORMAT_VERSION", "AGENTS"]

FORMAT, FORMAT_VERSION = "dockbench-policy", 1
AGENTS = ("dqn", "double-dqn", "dueling-dqn", "ppo")
_WEIGHTS = "policy weights file"
_MAX_MEMBERS = 4096
"""Most members of a policy .npz (one per array; a network has a few dozen)."""
_SB3_MEMBERS = {"data", "policy.pth"}  # what every stable-baselines3 .zip contains
_TRUST_HINT = ("pass --trust-model (trust_model=True) only if you trust where it came from, or "
               "evaluate the .npz/.json policy that `dockbench train` wrote")


@dataclass(frozen=True)
class PolicyFile:
    """A loaded policy: the numpy network and everything needed to feed and read it."""

    agent: str
    network: NumpyNetwork
    observation_mode: str
    observation_tf_s: float
    scaling: ObservationScaling
    stack: int
    action: ActionMapping
    metadata: dict[str, Any]
    path: Path


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_policy(stem: Path, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> Path:
    """Write ``stem.npz`` and ``stem.json``; returns the JSON path.

    ``metadata`` must hold agent, observation, action and network (see :func:`read_policy`);
    the weights' digest and shapes are added here.

    Args:
        stem: Path of the pair without suffix; its directory is created if missing.
        arrays: The network's arrays by name (stored as float32).
        metadata: The policy's metadata (JSON-serializable; numpy numbers, arrays and paths
            are converted).

    Returns:
        The path of ``stem.json``.

    Raises:
        TypeError: ``metadata`` holds a value JSON cannot represent.
        OSError: a file cannot be written.
    """
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v, dtype=np.float32) for k, v in arrays.items()})
    blob = buf.getvalue()
    meta = dict(metadata)
    meta["format"], meta["format_version"] = FORMAT, FORMAT_VERSION
    meta["weights"] = {"file": stem.name + ".npz", "sha256": hashlib.sha256(blob).hexdigest(),
                       "bytes": len(blob), "arrays": {k: list(np.shape(v)) for k, v in arrays.items()}}
    _atomic_write(stem.with_suffix(".npz"), blob)
    json_path = stem.with_suffix(".json")
    _atomic_write(json_path, (json.dumps(meta, indent=1, sort_keys=False, default=_json_default) + "\n").encode())
    return json_path


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def read_policy(path: str | Path, *, trust_model: bool = False, expected_agent: str | None = None) -> PolicyFile:
    """Load a policy from its ``.npz`` or ``.json`` (either names the pair), or a trusted SB3 ``.zip``.

    Args:
        path: The ``.npz``, the ``.json`` or (with ``trust_model``) an SB3 ``.zip``.
        trust_model: Allow a pickled SB3 ``.zip`` (``--trust-model``).
        expected_agent: The agent the file must be for, or None (any).

    Returns:
        The loaded policy (network, observation and action settings, metadata).

    Raises:
        UnsafeFileError: ``path`` is a pickled SB3 model and ``trust_model`` is False.
        ControllerNotFoundError: a file of the pair is missing.
        ConfigError: the files are inconsistent, corrupt, or for another agent.
    """
    p = Path(path)
    if p.suffix == ".zip":
        if not trust_model:
            raise UnsafeFileError(f"{p} is a pickled stable-baselines3 model: loading it can execute "
                                  f"arbitrary code; {_TRUST_HINT}")
        return _read_trusted_zip(p, expected_agent)
    if p.suffix not in (".npz", ".json"):
        raise ConfigError(f"policy file must be a .npz or .json written by `dockbench train` "
                          f"(or a stable-baselines3 .zip with --trust-model), got {p.name!r}")
    json_path, npz_path = p.with_suffix(".json"), p.with_suffix(".npz")
    for f in (json_path, npz_path):
        if not f.is_file():
            raise ControllerNotFoundError(f"policy file {f} not found: a policy is a .npz with a "
                                          f".json of the same name beside it")
    meta = _read_json(json_path)
    weights = meta.get("weights")
    if not isinstance(weights, dict):
        raise ConfigError(f"{json_path}: \"weights\" must be an object with the weights' sha256 and "
                          f"array shapes, got {type(weights).__name__}")
    blob = read_limited(npz_path, what=_WEIGHTS)
    if weights.get("sha256") != hashlib.sha256(blob).hexdigest():
        raise ConfigError(f"{npz_path.name} does not match its metadata {json_path.name} "
                          "(SHA-256 differs): the pair was mixed up or one file was modified")
    arrays = _read_npz(npz_path, blob)
    _check_shapes(arrays, weights.get("arrays"), npz_path, json_path)
    return _build(meta, arrays, json_path, expected_agent)


def _check_shapes(arrays: dict[str, np.ndarray], recorded: Any, npz_path: Path, json_path: Path) -> None:
    """The arrays must be those ``weights.arrays`` records (names and shapes), if it records any."""
    if recorded is None:
        return
    if not isinstance(recorded, dict):
        raise ConfigError(f"{json_path}: weights.arrays must map array names to shapes, "
                          f"got {type(recorded).__name__}")
    actual = {k: list(v.shape) for k, v in arrays.items()}
    bad = sorted(k for k in set(actual) | set(recorded) if actual.get(k) != recorded.get(k))
    if bad:
        k = bad[0]
        raise ConfigError(f"{npz_path.name}: array {k!r} has shape {actual.get(k, 'missing')} but "
                          f"{json_path.name} weights.arrays records {recorded.get(k, 'none')}")


def _read_json(path: Path) -> dict[str, Any]:
    # NaN stays readable: `dockbench train` writes training curves as they came
    meta = load_json(path, what="policy metadata file", finite=False)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ConfigError(f"{path} is not dockbench policy metadata (expected \"format\": \"{FORMAT}\")")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ConfigError(f"{path}: policy format version {meta.get('format_version')!r} is not "
                          f"supported (this dockbench reads version {FORMAT_VERSION})")
    return meta


def _read_npz(path: Path, blob: bytes) -> dict[str, np.ndarray]:
    """The arrays of an .npz, after its zip directory and each array's .npy header have shown
    that nothing in it unpacks beyond the limit of a policy weights file (a few MB of zip can
    hold GBs of zeros) or needs unpickling."""
    if blob.count(b"PK\x01\x02") > _MAX_MEMBERS:  # central directory entries (an upper bound), before
        raise ConfigError(f"{path} has more than {_MAX_MEMBERS} members; a policy .npz holds a "  # they are parsed
                          "few arrays")
    try:
        with zipfile.ZipFile(io.BytesIO(blob)) as zf:
            names = set(zf.namelist())
            if names >= _SB3_MEMBERS:
                raise UnsafeFileError(f"{path} is a stable-baselines3 model (a pickle) renamed to .npz; "
                                      f"{_TRUST_HINT}")
            _check_unpacked_size(path, zf)
    except zipfile.BadZipFile:
        raise ConfigError(f"{path} is not an .npz archive") from None
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:  # truncated data, a bad CRC
        raise ConfigError(f"{path} is a damaged .npz archive: {exc}") from None


def _check_unpacked_size(path: Path, zf: zipfile.ZipFile) -> None:
    """Every member's unpacked size (the zip directory's) and every array's size (its .npy
    header's shape x itemsize), in total within the policy weights limit; nothing is
    decompressed but the headers."""
    from numpy.lib import format as npy

    limit = limit_bytes(_WEIGHTS)
    members = zf.infolist()
    listed = sum(m.file_size for m in members)
    if listed > limit:
        raise ConfigError(too_large(path, _WEIGHTS, listed, limit, unpacked=True))
    arrays = 0
    for m in members:
        if not m.filename.endswith(".npy"):
            raise ConfigError(f"{path}: member {describe_value(m.filename)} is not an array (.npy); "
                              "a policy .npz holds arrays only")
        try:
            with zf.open(m) as fh:
                version = npy.read_magic(fh)
                if version not in ((1, 0), (2, 0)):
                    raise ValueError(f".npy format version {version[0]}.{version[1]}; policies use 1.0 or 2.0")
                read_header = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
                shape, _, dtype = read_header(fh)
        except (ValueError, OSError, EOFError) as exc:
            raise ConfigError(f"{path}: member {describe_value(m.filename)} is not a readable .npy array "
                              f"({exc})") from None
        if dtype.hasobject:
            raise UnsafeFileError(f"{path} holds pickled (object) arrays, which are never loaded "
                                  f"({describe_value(m.filename)})")
        arrays += math.prod(shape) * dtype.itemsize
        if arrays > limit:
            raise ConfigError(too_large(path, _WEIGHTS, arrays, limit, unpacked=True))


def _build(meta: dict[str, Any], arrays: dict[str, np.ndarray], path: Path,
           expected_agent: str | None) -> PolicyFile:
    agent = meta.get("agent")
    if agent not in AGENTS:
        raise ConfigError(f"{path}: agent must be one of {', '.join(AGENTS)}, got {agent!r}")
    if expected_agent is not None and agent != expected_agent:
        raise ConfigError(f"{path} is a {agent!r} policy, not {expected_agent!r}: "
                          f"evaluate it as {agent}={path}")
    try:
        obs, act, net = meta["observation"], meta["action"], meta["network"]
        mode = obs["mode"]
        scaling = ObservationScaling.from_dict(obs)
        action = ActionMapping.from_dict(act)
        network = NumpyNetwork(net["kind"], arrays)
        tf_s = float(obs.get("tf_s", 0.2))
        stack = obs.get("stack", 1)
    except ConfigError as exc:  # the arrays do not form a network, or a bad scale/action value
        raise ConfigError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: incomplete policy metadata ({type(exc).__name__}: {exc}); "
                          "needs observation.mode/scale, action.kind and network.kind") from None
    if mode not in OBSERVATION_MODES:
        raise ConfigError(f"{path}: observation.mode must be one of {', '.join(OBSERVATION_MODES)}, got {mode!r}")
    n_obs = OBSERVATION_MODES[mode]
    if not (isinstance(stack, int) and 1 <= stack <= 64):
        raise ConfigError(f"{path}: observation.stack must be an integer in [1, 64], got {stack!r}")
    if network.n_in != n_obs * stack or len(scaling.scale) != n_obs:
        raise ConfigError(f"{path}: observation mode {mode!r} has {n_obs} features (x {stack} stacked) "
                          f"but the network takes {network.n_in} and the scaling has {len(scaling.scale)}")
    n_out = 3 if action.kind == "discrete" else 1
    if network.n_out != n_out:
        raise ConfigError(f"{path}: a {action.kind!r} action needs {n_out} network outputs, "
                          f"the network has {network.n_out}")
    return PolicyFile(agent, network, mode, tf_s, scaling, stack, action, meta, path)


def _read_trusted_zip(path: Path, expected_agent: str | None) -> PolicyFile:
    """SB3 .zip (trusted): weights from the model, metadata from the JSON beside it."""
    if not path.is_file():
        raise ControllerNotFoundError(f"model file {path} not found")
    candidates = [path.with_suffix(".json"), path.with_name("policy.json")]
    side = next((c for c in candidates if c.is_file()), None)
    if side is None:
        raise ConfigError(f"{path}: a stable-baselines3 .zip does not record the observation scaling "
                          f"or action mapping; expected {candidates[0].name} or policy.json beside it "
                          "(as `dockbench train` writes)")
    meta = _read_json(side)
    agent = meta.get("agent")
    from dockbench.agents.export import load_sb3_arrays  # torch: only on this opt-in path

    arrays = load_sb3_arrays(path, str(agent))
    return _build(meta, arrays, path, expected_agent)
