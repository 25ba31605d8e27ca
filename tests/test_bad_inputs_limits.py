"""Resource limits on what dockbench reads: special files, oversized files, TOML extremes,
decompression bombs, controller modules that fail to import, extreme `dockbench waves` values.

Each case is a subprocess whose address space is capped (:data:`MEMORY_LIMIT`), so a
regression that reads or unpacks something whole fails fast instead of eating the machine's
memory; each must exit 2 with one line naming the file or field and write nothing."""

from __future__ import annotations

import functools
import hashlib
import io
import json
import os
import resource
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from tests import test_bad_inputs
from tests.test_bad_inputs import ENV, GOOD_SUITE, SHIPPED, UC, assert_clean_failure, snapshot

MEMORY_LIMIT = 1 << 30
"""Address space of each subprocess: a dockbench run needs ~0.7 GiB; a 2 GiB array cannot fit."""

finished_run = test_bad_inputs.finished_run  # its module-scoped run, a fixture here too


def _cap_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def run(args, cwd, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "dockbench.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env={**ENV, **(env or {})}, timeout=timeout, preexec_fn=_cap_memory)


def _run_suite(tmp_path, suite, *extra):
    return run(["run", "--suite", str(suite), "--controllers", f"{UC}:SimplePD", "--workers", "0",
                "--out", str(tmp_path / "out"), "--no-report", "--no-progress", *extra], tmp_path, timeout=60)


def _sparse(path: Path, size: int) -> Path:
    """A file of ``size`` bytes that takes no disk space (a hole)."""
    with open(path, "wb") as fh:
        fh.truncate(size)
    return path


# -- suite files: special files and sizes ----------------------------------------------------
def _fifo(d: Path) -> Path:
    os.mkfifo(d / "suite.toml")
    return d / "suite.toml"


SPECIAL_SUITES = [
    ("dev-zero", lambda d: Path("/dev/zero"), "suite file /dev/zero is a character device, not a regular file"),
    ("fifo", _fifo, "suite.toml is a FIFO (named pipe), not a regular file"),  # would block forever
    ("directory", lambda d: (d / "s.toml").mkdir() or d / "s.toml", "s.toml is a directory, not a regular file"),
    ("300-mb", lambda d: _sparse(d / "suite.toml", 300 << 20),
     "suite.toml is 300 MB, above the 8 MB limit for a suite file; set DOCKBENCH_MAX_FILE_MB to raise it"),
]


@pytest.mark.parametrize("name,make,message", SPECIAL_SUITES, ids=[c[0] for c in SPECIAL_SUITES])
def test_suite_that_is_no_regular_file_or_too_large(tmp_path, name, make, message):
    suite = make(tmp_path)
    before = snapshot(tmp_path)
    assert_clean_failure(_run_suite(tmp_path, suite), message)
    assert snapshot(tmp_path) == before and not (tmp_path / "out").exists()


def test_the_size_limit_can_be_raised_and_must_be_a_number(finished_run, tmp_path):
    """A 9 MB threshold file (long comments) is refused by default, read with the limit raised."""
    bounds = tmp_path / "t.toml"
    bounds.write_text("[simple-pd]\nsuccess_rate = { min = 0.1 }\n" + ("# " + "x" * 1000 + "\n") * 9000)
    check = ["check", str(finished_run), "--thresholds", str(bounds)]
    before = snapshot(finished_run)
    assert_clean_failure(run(check, tmp_path), "MB, above the 8 MB limit for a thresholds file; "
                                               "set DOCKBENCH_MAX_FILE_MB to raise it")
    assert snapshot(finished_run) == before
    assert_clean_failure(run(check, tmp_path, env={"DOCKBENCH_MAX_FILE_MB": "lots"}),
                         "DOCKBENCH_MAX_FILE_MB must be a number of megabytes > 0, got 'lots'")
    r = run(check, tmp_path, env={"DOCKBENCH_MAX_FILE_MB": "16"})
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("make,message", [
    (lambda d: Path("/dev/zero"), "thresholds file /dev/zero is a character device, not a regular file"),
    (lambda d: os.mkfifo(d / "t.toml") or d / "t.toml", "t.toml is a FIFO (named pipe), not a regular file"),
    (lambda d: _sparse(d / "t.toml", 20 << 20), "t.toml is 20 MB, above the 8 MB limit for a thresholds file"),
], ids=["dev-zero", "fifo", "20-mb"])
def test_threshold_file_that_is_no_regular_file(finished_run, tmp_path, make, message):
    before = snapshot(finished_run)
    assert_clean_failure(run(["check", str(finished_run), "--thresholds", str(make(tmp_path))], tmp_path), message)
    assert snapshot(finished_run) == before


# -- suite and threshold TOML at the extremes -------------------------------------------------
def _suite_with(old: str, new: str) -> str:
    assert old in GOOD_SUITE
    return GOOD_SUITE.replace(old, new)


def _conditions(n: int, episodes: int) -> str:
    return (f'[suite]\nname = "grid"\nepisodes = {episodes}\n'
            + "".join(f'[[conditions]]\nname = "c{i}"\nhs_m = 2.0\ntp_s = 8.0\n' for i in range(n)))


TOML_SUITES = [
    ("nested-5000-deep", GOOD_SUITE + "\n[dynamics]\nmass_kg = " + "[" * 5000 + "]" * 5000 + "\n",
     "nests lists or tables more than 64 levels deep"),  # tomllib itself recurses too deep
    ("nested-100-deep", GOOD_SUITE + "\n[dynamics]\nmass_kg = " + "[" * 100 + "]" * 100 + "\n",
     "nests lists or tables more than 64 levels deep"),
    ("episodes-5000-digits", _suite_with("episodes = 2", "episodes = " + "9" * 5000),
     "is not valid TOML: Exceeds the limit (4300 digits) for integer string conversion"),
    ("seed-4000-digits", _suite_with("seed = 1", "seed = " + "9" * 4000),
     "suite.seed must be <= 9.22337e+18, got an integer of 4000 digits"),
    ("seed-hex-5000-digits", _suite_with("seed = 1", "seed = 0x" + "f" * 5000),
     "suite.seed must be <= 9.22337e+18, got an integer of 6021 digits"),
    ("hs-huge-int", _suite_with("hs_m = 2.0", "hs_m = " + "9" * 400), "conditions[ss4].hs_m must be <= 20 m"),
    ("dt-denormal", GOOD_SUITE + "\n[dynamics]\ndt_s = 5e-324\n",
     "success.time_limit_s / dynamics.dt_s must be <= 1e6 steps, got inf"),
    ("tp-tiny", _suite_with("tp_s = 8.0", "tp_s = 1e-300"), "conditions[ss4].tp_s must be >= 0.5 s, got 1e-300"),
    ("tp-denormal", _suite_with("tp_s = 8.0", "tp_s = 5e-324"), "conditions[ss4].tp_s must be >= 0.5 s"),
    ("suite-description-long", _suite_with('name = "mini"', f'name = "mini"\ndescription = "{"x" * 1001}"'),
     "suite.description must be at most 1000 characters, got 1001"),
    ("condition-description-20k", _suite_with('name = "ss4"', f'name = "ss4"\ndescription = "{"<b>" * 7000}"'),
     "conditions[ss4].description must be at most 1000 characters, got 21000"),
    ("typo-key-1mb", _suite_with("hs_m = 2.0", "hs_m = 2.0\n" + "h" * 1_000_000 + " = 1"),
     "unknown key 'hhhhhhhhhhhh"),
    ("condition-name-1mb", _suite_with('name = "ss4"', f'name = "{"s" * 1_000_000}"'),
     "conditions[0].name must be at most 1000 characters, got 1000000"),
    ("257-conditions", _conditions(257, 1), "a suite may have at most 256 [[conditions]], got 257"),
    ("2e6-episodes-per-run", _conditions(200, 10_000),
     "suite.episodes 10000 x 200 conditions is 2000000 episodes per controller, above the 1000000 limit of a run"),
]


@pytest.mark.parametrize("name,text,message", TOML_SUITES, ids=[c[0] for c in TOML_SUITES])
def test_suite_toml_extremes(tmp_path, name, text, message):
    p = tmp_path / "suite.toml"
    p.write_text(text)
    before = snapshot(tmp_path)
    r = _run_suite(tmp_path, p)
    assert_clean_failure(r, message)
    assert len(r.stderr) < 2000  # a megabyte key is not echoed whole
    assert snapshot(tmp_path) == before and not (tmp_path / "out").exists()


def test_episodes_override_is_held_to_the_per_run_limit(tmp_path):
    """--episodes 1000000 on a suite of 2 sea states: 2e6 episodes, refused before anything is
    written (it used to pass validation and die in MemoryError with the files begun)."""
    p = tmp_path / "suite.toml"
    p.write_text(GOOD_SUITE + '\n[[conditions]]\nname = "ss5"\nhs_m = 3.0\ntp_s = 9.0\n')
    before = snapshot(tmp_path)
    assert_clean_failure(_run_suite(tmp_path, p, "--episodes", "1000000"),
                         "--episodes 1000000 x 2 conditions is 2000000 episodes per controller, above the "
                         "1000000 limit of a run")
    assert snapshot(tmp_path) == before and not (tmp_path / "out").exists()


def test_all_controllers_together_are_held_to_a_run_limit(tmp_path):
    """4 controllers x 2 sea states x 300 000 episodes: each controller within its 1e6, but 2.4e6
    episodes in all, which a run's summary would need ~3.6 GB to read: refused before anything
    is written (validation used to pass it and start the run)."""
    before = snapshot(tmp_path)
    r = run(["run", "--suite", "smoke", "--controllers", "pid,lqr,kf-lqr,ppo", "--episodes", "300000",
             "--out", str(tmp_path / "out")], tmp_path)
    assert_clean_failure(r, "4 controllers x 2 conditions x 300000 episodes is 2400000 episodes, above the "
                            "2000000 limit of a run")
    assert snapshot(tmp_path) == before and not (tmp_path / "out").exists()


@pytest.mark.parametrize("text,message", [
    ("[simple-pd]\nsuccess_rate = " + "[" * 5000 + "]" * 5000 + "\n", "nests lists or tables more than 64 levels deep"),
    ('[simple-pd]\n"impact_velocity.median" = { max = ' + "9" * 400 + " }\n",
     'impact_velocity.median.max must be a finite number, got an integer of 400 digits'),
    ('[simple-pd]\n"impact_velocity.median" = { max = ' + "9" * 5000 + " }\n",
     "is not valid TOML: Exceeds the limit (4300 digits)"),
    ("[" + "x" * 100_000 + "]\nsuccess_rate = { min = 0.5 }\n", "controller 'xxxxxxxx"),
], ids=["nested", "bound-400-digits", "bound-5000-digits", "controller-100k"])
def test_threshold_toml_extremes(finished_run, tmp_path, text, message):
    t = tmp_path / "t.toml"
    t.write_text(text)
    before = snapshot(finished_run)
    r = run(["check", str(finished_run), "--thresholds", str(t)], tmp_path)
    assert_clean_failure(r, message)
    assert len(r.stderr) < 2000
    assert snapshot(finished_run) == before


# -- policy files -------------------------------------------------------------------------------
def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _npy_header(shape: tuple[int, ...]) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f4", "fortran_order": False, "shape": shape})
    return buf.getvalue()


BLOCK = 1 << 24
ZERO_BLOCK = bytes(BLOCK)


class _ZeroBlocks:
    """zipfile's deflate compressor for a member written as a header and then blocks of
    ``BLOCK`` zeros: each zero block gets one precompressed, self-contained deflate block
    (compressed once, ended by a full flush, so it refers to nothing before it), anything else
    is compressed and full-flushed too. 2 GiB of zeros then take seconds, not a minute, to
    write; zipfile still computes the CRC and the sizes of what was written."""

    def __init__(self) -> None:
        zeros = zlib.compressobj(9, zlib.DEFLATED, -15)
        self.block = zeros.compress(ZERO_BLOCK) + zeros.flush(zlib.Z_FULL_FLUSH)
        self.co = zlib.compressobj(9, zlib.DEFLATED, -15)

    def compress(self, data: bytes) -> bytes:
        if data == ZERO_BLOCK:
            return self.block
        return self.co.compress(data) + self.co.flush(zlib.Z_FULL_FLUSH)

    def flush(self) -> bytes:
        return self.co.flush(zlib.Z_FINISH)


@functools.cache
def _bomb_files(data_bytes: int, shape: tuple[int, ...], members: int) -> tuple[bytes, str]:
    buf = io.BytesIO()
    with np.load(SHIPPED / "ppo.npz") as npz, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for k in npz.files:
            if k != "mlp.3.bias":
                zf.writestr(f"{k}.npy", _npy(npz[k]))
        with zf.open("mlp.3.bias.npy", "w", force_zip64=True) as fh:
            fh._compressor = _ZeroBlocks()
            fh.write(_npy_header(shape))
            for _ in range(data_bytes // BLOCK):
                fh.write(ZERO_BLOCK)
            fh.write(bytes(data_bytes % BLOCK))
        for i in range(members):
            zf.writestr(f"extra{i}.npy", b"")
    blob = buf.getvalue()
    meta = json.loads((SHIPPED / "ppo.json").read_text())
    meta["weights"]["sha256"] = hashlib.sha256(blob).hexdigest()
    return blob, json.dumps(meta)


def _bomb(d: Path, *, data_bytes: int, shape: tuple[int, ...], members: int = 0) -> Path:
    """The shipped ppo policy with its last bias replaced by an array whose .npy header says
    ``shape`` (float32) followed by ``data_bytes`` zeros (2 GiB of them compress to ~2 MB),
    plus ``members`` extra empty members; the JSON's digest follows, so only the size checks
    stand between the file and the memory."""
    d.mkdir(exist_ok=True)
    blob, meta = _bomb_files(data_bytes, shape, members)
    (d / "policy.npz").write_bytes(blob)
    (d / "policy.json").write_text(meta)
    return d / "policy.npz"


def _deep_json(d: Path) -> Path:
    d.mkdir(exist_ok=True)
    (d / "policy.npz").write_bytes((SHIPPED / "ppo.npz").read_bytes())
    (d / "policy.json").write_text('{"format": "dockbench-policy", "x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    return d / "policy.npz"


def _huge_npz(d: Path) -> Path:
    d.mkdir(exist_ok=True)
    (d / "policy.json").write_bytes((SHIPPED / "ppo.json").read_bytes())
    return _sparse(d / "policy.npz", 300 << 20)


GIB = 1 << 30
POLICY_CASES = [
    ("2-gib-array", lambda d: _bomb(d, data_bytes=2 * GIB, shape=(GIB // 2,)),
     "policy.npz unpacks to 2 GB, above the 256 MB limit for a policy weights file"),
    ("header-claims-2-gib", lambda d: _bomb(d, data_bytes=64, shape=(GIB // 2,)),
     "policy.npz unpacks to 2 GB, above the 256 MB limit for a policy weights file"),
    ("5000-members", lambda d: _bomb(d, data_bytes=4, shape=(1,), members=5000),
     "policy.npz has more than 4096 members"),
    ("300-mb-file", _huge_npz, "policy.npz is 300 MB, above the 256 MB limit for a policy weights file"),
    ("json-100k-deep", _deep_json, "policy.json nests lists or tables more than 64 levels deep"),
]


@pytest.mark.parametrize("name,make,message", POLICY_CASES, ids=[c[0] for c in POLICY_CASES])
def test_policy_files_beyond_the_limits(tmp_path, name, make, message):
    policy = make(tmp_path / "policy")
    before = snapshot(tmp_path)
    r = test_bad_inputs.run_with_policy(tmp_path, policy, run=run)  # this module's run: memory-capped
    assert_clean_failure(r, message)
    assert snapshot(tmp_path) == before and not (tmp_path / "out").exists()


def test_the_bomb_is_live():
    """The 2 GiB case means something: the file is small, and loading it whole does not fit
    in the subprocesses' address space (as it did, at 2.3 GB, before the size checks)."""
    code = ("import numpy as np, sys; np.load(sys.argv[1])['mlp.3.bias']")
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = _bomb(Path(d), data_bytes=2 * GIB, shape=(GIB // 2,))
        assert path.stat().st_size < 8 << 20
        r = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True,
                           preexec_fn=_cap_memory, timeout=120)
    assert r.returncode != 0 and "MemoryError" in r.stderr, r.stderr[-500:]


# -- controller modules that fail to import ----------------------------------------------------
@pytest.mark.parametrize("source,message", [
    ("class Cls:\n    def reset(self\n", "module 'limits_broken' for controller 'limits_broken:Cls' failed to "
                                          "import: SyntaxError: "),
    ("raise ValueError('no config\\nfor you')\n", "module 'limits_broken' for controller 'limits_broken:Cls' "
                                                  "failed to import: ValueError: no config for you"),
    ("import sys\nsys.exit(3)\n", "failed to import: SystemExit: 3"),
], ids=["syntax-error", "value-error", "sys-exit"])
def test_controller_module_that_fails_to_import(tmp_path, source, message):
    (tmp_path / "limits_broken.py").write_text(source)
    before = snapshot(tmp_path)
    r = run(["run", "--suite", "smoke", "--controllers", "limits_broken:Cls", "--out", str(tmp_path / "out")],
            tmp_path)
    assert_clean_failure(r, message)
    assert {k: v for k, v in snapshot(tmp_path).items() if "__pycache__" not in k} == before
    assert not (tmp_path / "out").exists()


# -- dockbench waves at the extremes -------------------------------------------------------------
WAVES = ["waves", "--hs-m", "2", "--tp-s", "8"]


def _waves(**kw):
    args = list(WAVES)
    for k, v in kw.items():
        flag = "--" + k.replace("_", "-")
        if flag in args:
            args[args.index(flag) + 1] = v
        else:
            args += [flag, v]
    return args


@pytest.mark.parametrize("args,message", [
    (_waves(hs_m="1e308"), "hs_m must be <= 20 m, got 1e+308"),
    (_waves(hs_m="inf"), "hs_m must be a finite number (in m), got inf"),
    (_waves(tp_s="1e-300"), "tp_s must be >= 0.5 s, got 1e-300"),
    (_waves(tp_s="nan"), "tp_s must be a finite number (in s), got nan"),
    (_waves(seed="9" * 30), "--seed must be <= 9.22337e+18, got " + "9" * 30),
    (_waves(plot="/nonexistent/x.png"), "--plot /nonexistent/x.png: directory /nonexistent does not exist"),
], ids=["hs-1e308", "hs-inf", "tp-1e-300", "tp-nan", "seed-huge", "plot-no-directory"])
def test_waves_extremes(tmp_path, args, message):
    assert_clean_failure(run(args, tmp_path, timeout=60), message)
    assert not list(tmp_path.iterdir())


def test_waves_plot_onto_a_directory(tmp_path):
    (tmp_path / "x.png").mkdir()
    assert_clean_failure(run(_waves(plot=str(tmp_path / "x.png")), tmp_path, timeout=60),
                         "x.png: is a directory; give a file name")
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"] and not list((tmp_path / "x.png").iterdir())
