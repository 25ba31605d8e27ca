"""A catalogue of malformed inputs: each exits 2 with one line naming the field or file, no
traceback, and nothing written or overwritten."""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
UC = "tests.fixtures.user_controllers"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

GOOD_SUITE = """
[suite]
name = "mini"
seed = 1
episodes = 2
[[conditions]]
name = "ss4"
hs_m = 2.0
tp_s = 8.0
"""


def _suite_with(old: str, new: str) -> str:
    assert old in GOOD_SUITE
    return GOOD_SUITE.replace(old, new)


SUITE_CASES = [
    ("empty", "", "missing [suite] table"),
    ("garbage", b"\x00\xff\xfe\x9c binary", "is not UTF-8 text"),
    ("bad-toml", "[suite\nname = 'x'", "is not valid TOML"),
    ("hs-negative", _suite_with("hs_m = 2.0", "hs_m = -2.0"), "conditions[ss4].hs_m must be > 0 m, got -2.0"),
    ("tp-nan", _suite_with("tp_s = 8.0", "tp_s = nan"), "conditions[ss4].tp_s must be a finite number (in s), got nan"),
    ("gamma-string", _suite_with("tp_s = 8.0", "tp_s = 8.0\ngamma = 'high'"),
     "conditions[ss4].gamma must be a number, got str 'high'"),
    ("gamma-beyond-dnv", _suite_with("tp_s = 8.0", "tp_s = 8.0\ngamma = 10.0"),
     "conditions[ss4].gamma must be <= 7"),
    ("episodes-huge", _suite_with("episodes = 2", "episodes = 1000000000"), "suite.episodes must be <= 1e+06"),
    ("typo-key", _suite_with("hs_m = 2.0", "hs = 2.0"), "unknown key 'hs' in conditions[ss4]"),
    ("typo-section", GOOD_SUITE + "\n[sensor]\nheight_noise_m = 0.1\n", "unknown section 'sensor'"),
    ("duplicate-condition", GOOD_SUITE + "\n[[conditions]]\nname = 'ss4'\nhs_m = 1.0\ntp_s = 6.0\n",
     "duplicate condition name 'ss4'"),
    ("no-conditions", "[suite]\nname = 'x'\n", "needs at least one [[conditions]]"),
    ("dt-zero", GOOD_SUITE + "\n[dynamics]\ndt_s = 0.0\n", "dynamics.dt_s must be > 0 s, got 0.0"),
    ("thrust-inverted", GOOD_SUITE + "\n[dynamics]\nu_min_mps2 = 15.0\nu_max_mps2 = 12.0\n",
     "dynamics.u_min_mps2 must be < u_max_mps2"),
    ("height-reversed", GOOD_SUITE + "\n[initial]\nheight_m = [5.0, 2.0]\n", "initial.height_m must be [low, high]"),
    ("too-many-steps", GOOD_SUITE + "\n[dynamics]\ndt_s = 0.001\n[success]\ntime_limit_s = 3600.0\n",
     "must be <= 1e6 steps"),
    ("condition-path", _suite_with('name = "ss4"', 'name = "../../etc"'),
     "conditions[../../etc].name must be 1-64 characters"),
    ("latency-negative", GOOD_SUITE + "\n[sensors]\nlatency_steps = -1\n", "sensors.latency_steps must be >= 0"),
    ("start-above-box", GOOD_SUITE + "\n[initial]\nheight_m = [40.0, 40.0]\n",
     "initial.height_m must stay below success.max_height_m"),
    ("start-below-crest", _suite_with("episodes = 2", "episodes = 20")
     + '\n[initial]\nheight_m = [0.01, 0.01]\nreference = "mean_sea_level"\n',
     "is not above the deck, which is at"),
    ("wrong-type-table", GOOD_SUITE + "\n[dynamics]\nmass_kg = [1.0]\n", "dynamics.mass_kg must be a number, got list"),
]


def run(args, cwd):
    return subprocess.run([sys.executable, "-m", "dockbench.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=ENV, timeout=120)


def snapshot(path: Path) -> dict[str, str]:
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(path.rglob("*")) if p.is_file()}


def assert_clean_failure(r, message):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("dockbench: error: ") and message in lines[0], lines[0]
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("name,text,message", SUITE_CASES, ids=[c[0] for c in SUITE_CASES])
def test_bad_suite_files(tmp_path, name, text, message):
    p = tmp_path / "suite.toml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    before = snapshot(tmp_path)
    r = run(["run", "--suite", str(p), "--controllers", f"{UC}:SimplePD", "--out", str(tmp_path / "out")], tmp_path)
    assert_clean_failure(r, message)
    assert snapshot(tmp_path) == before  # nothing written, nothing touched


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bad") / "run"
    r = run(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "2", "--workers", "0",
             "--out", str(out), "--no-report", "--no-progress"], out.parent)
    assert r.returncode == 0, r.stderr
    return out


THRESHOLD_CASES = [
    ("empty", "", "has no bounds"),
    ("garbage", b"\x89PNG\x00\x00", "is not UTF-8 text"),
    ("unknown-controller", "[lqr]\nsuccess_rate = { min = 0.9 }\n", "controller 'lqr' is not in this run"),
    ("unknown-metric", "[simple-pd]\nimpact = { max = 0.4 }\n", "unknown metric 'impact'"),
    ("nan-bound", "[simple-pd]\nsuccess_rate = { min = nan }\n", "success_rate.min must be a finite number"),
    ("bare-number", "[simple-pd]\nsuccess_rate = 0.9\n", "must be a table like { max = 0.4 }"),
    ("use-ci-not-bool", "[simple-pd]\nsuccess_rate = { min = 0.9, use_ci = 'yes' }\n", "use_ci must be true or false"),
]


@pytest.mark.parametrize("name,text,message", THRESHOLD_CASES, ids=[c[0] for c in THRESHOLD_CASES])
def test_bad_threshold_files(finished_run, tmp_path, name, text, message):
    t = tmp_path / "t.toml"
    t.write_bytes(text if isinstance(text, bytes) else text.encode())
    before = snapshot(finished_run)
    assert_clean_failure(run(["check", str(finished_run), "--thresholds", str(t)], tmp_path), message)
    assert snapshot(finished_run) == before


CLI_CASES = [
    ("episodes-zero", ["run", "--suite", "smoke", "--episodes", "0"], "--episodes must be an integer in [1, 1000000]"),
    ("workers-negative", ["run", "--suite", "smoke", "--workers", "-1"], "--workers must be in [0, 256]"),
    ("seed-negative", ["run", "--suite", "smoke", "--seed", "-5"], "--seed must be an integer in [0, 2^63-1]"),
    ("unknown-controller", ["run", "--suite", "smoke", "--controllers", "pdi"], "unknown controller 'pdi'"),
    ("not-callable", ["run", "--suite", "smoke", "--controllers", "math:pi"], "'math:pi' is not a class or factory"),
    ("no-attr", ["run", "--suite", "smoke", "--controllers", "math:nope"], "module 'math' has no attribute 'nope'"),
    ("not-a-controller", ["run", "--suite", "smoke", "--controllers", "collections:OrderedDict"],
     "without a callable reset()"),
    ("duplicate-controller", ["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD,{UC}:SimplePD"],
     "--controllers names 'simple-pd' twice"),
    ("missing-policy", ["run", "--suite", "smoke", "--controllers", "ppo=/nonexistent/p.npz"],
     "policy file for 'ppo' not found"),
    ("policy-own-name", ["run", "--suite", "smoke", "--controllers", "myppo=/nonexistent/p.npz"],
     "in ID=PATH, ID is the registered controller the policy file is for"),
    ("resume-without-out", ["run", "--suite", "smoke", "--resume"], "--resume needs --out DIR"),
    ("resume-and-force", ["run", "--suite", "smoke", "--resume", "--force", "--out", "x"],
     "--resume continues a run and --force replaces it"),
    ("empty-out", ["run", "--suite", "smoke", "--out", ""], "--out must name a directory"),
    ("episodes-not-int", ["run", "--suite", "smoke", "--episodes", "abc"],
     "argument --episodes: invalid int value: 'abc'"),
    ("waves-duration", ["waves", "--hs-m", "2", "--tp-s", "8", "--duration-s", "1"], "--duration-s must be in [60, 36000]"),
    ("check-nothing", ["check", "."], "needs --thresholds FILE and/or --baseline DIR"),
    ("tolerance-text", ["check", ".", "--baseline", ".", "--tolerance", "lots"], "not a dockbench run directory"),
]


@pytest.mark.parametrize("name,args,message", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_bad_cli_arguments(tmp_path, name, args, message):
    if args[0] == "run" and "--out" not in args and "--resume" not in args:
        args = [*args, "--out", str(tmp_path / "out")]
    assert_clean_failure(run(args, tmp_path), message)
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()



@pytest.mark.parametrize("text,message", [
    (None, "--check: thresholds file not found"),
    ("[pidd]\nsuccess_rate = { min = 0.9 }\n", "--check: ") ,
    ("[pid]\n\"impact_velocity.p97\" = { max = 0.5 }\n", "unknown metric"),
    ("[pid.conditions.ss9]\nsuccess_rate = { min = 0.9 }\n", "unknown condition 'ss9'"),
], ids=["missing", "controller", "metric", "condition"])
def test_a_bad_check_file_stops_the_run_before_it_starts(tmp_path, text, message):
    """run --check FILE validates the gate against the run's controllers and sea states first:
    a typo must not cost a whole run and then exit 2 with nothing gated."""
    if text is not None:
        (tmp_path / "gate.toml").write_text(text)
    r = run(["run", "--suite", "smoke", "--controllers", "pid", "--check", "gate.toml", "--out", "out"], tmp_path)
    assert_clean_failure(r, message)
    if text is not None and "pidd" in text:
        assert "controller 'pidd' is not in this run" in r.stderr and "did you mean 'pid'" in r.stderr
    assert not (tmp_path / "out").exists()


# -- policy files given as ID=PATH -------------------------------------------------------------
SHIPPED = ROOT / "agents" / "policies"
MARKER = "UNPICKLED"  # created in the policy directory if a payload below is ever unpickled


class _Payload:
    """Unpickling this creates the file ``path``: a pickle that must never be loaded."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _policy(d: Path, *, arrays=None, rehash=True, edit=None) -> Path:
    """The shipped ppo policy copied to d/policy.npz + d/policy.json; ``arrays`` replace some of
    its weights (the JSON's sha256 then follows unless ``rehash`` is False, so the check behind
    the hash is what fails); ``edit(meta)`` changes the JSON. Returns the .npz path."""
    d.mkdir(exist_ok=True)
    meta = json.loads((SHIPPED / "ppo.json").read_text())
    blob = (SHIPPED / "ppo.npz").read_bytes()
    if arrays is not None:
        with np.load(SHIPPED / "ppo.npz") as npz:
            weights = {k: npz[k] for k in npz.files}
        buf = io.BytesIO()
        np.savez(buf, **{**weights, **arrays})  # object arrays are pickled here (allow_pickle)
        blob = buf.getvalue()
        if rehash:
            meta["weights"]["sha256"] = hashlib.sha256(blob).hexdigest()
    if edit is not None:
        edit(meta)
    (d / "policy.npz").write_bytes(blob)
    (d / "policy.json").write_text(json.dumps(meta))
    return d / "policy.npz"


def _sb3_zip(d: Path, name: str = "model.zip") -> Path:
    """What stable-baselines3 saves (a zip with ``data`` and a pickled ``policy.pth``), whose
    pickle would create the marker file; the policy JSON beside it, as `dockbench train` writes."""
    d.mkdir(exist_ok=True)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("data", "{}")
        zf.writestr("policy.pth", pickle.dumps(_Payload(d / MARKER)))
    (d / name).write_bytes(buf.getvalue())
    (d / Path(name).with_suffix(".json")).write_bytes((SHIPPED / "ppo.json").read_bytes())
    return d / name


def _sb3_renamed(d: Path) -> Path:
    blob = _sb3_zip(d, "policy.zip").read_bytes()
    path = _policy(d, edit=lambda m: m["weights"].update(sha256=hashlib.sha256(blob).hexdigest()))
    path.write_bytes(blob)
    return path


def _without_json(d: Path) -> Path:
    path = _policy(d)
    path.with_suffix(".json").unlink()
    return path


def _json_bytes(data: bytes):
    def make(d: Path) -> Path:
        path = _policy(d)
        path.with_suffix(".json").write_bytes(data)
        return path
    return make


def _tampered(d: Path) -> Path:
    with np.load(SHIPPED / "ppo.npz") as npz:
        w = npz["mlp.3.weight"].copy()
    w[0, 0] += 1.0
    return _policy(d, arrays={"mlp.3.weight": w}, rehash=False)


def _shapes_and_json(d: Path) -> Path:
    """mlp.1.weight (32, 31) after a 32-wide layer, and weights.arrays updated to say so."""
    return _policy(d, arrays={"mlp.1.weight": np.zeros((32, 31), np.float32)},
                   edit=lambda m: m["weights"]["arrays"].update({"mlp.1.weight": [32, 31]}))


POLICY_CASES = [
    ("shape-not-in-json", lambda d: _policy(d, arrays={"mlp.1.weight": np.zeros((32, 31), np.float32)}),
     ["policy.npz: array 'mlp.1.weight' has shape [32, 31] but policy.json weights.arrays records [32, 32]"]),
    ("narrower-layer-not-in-json", lambda d: _policy(d, arrays={  # a consistent network, not the recorded one
        "mlp.2.weight": np.zeros((8, 32), np.float32), "mlp.2.bias": np.zeros(8, np.float32),
        "mlp.3.weight": np.zeros((1, 8), np.float32)}),
     ["policy.npz: array 'mlp.2.bias' has shape [8] but policy.json weights.arrays records [16]"]),
    ("shapes-disagree", _shapes_and_json, ["policy.json: layer 1 expects 31 inputs but layer 0 gives 32"]),
    ("object-arrays", lambda d: _policy(d, arrays={"mlp.3.bias": np.array([_Payload(d / MARKER)], dtype=object)}),
     ["policy.npz holds pickled (object) arrays, which are never loaded"]),
    ("sb3-zip", _sb3_zip, ["model.zip is a pickled stable-baselines3 model", "pass --trust-model"]),
    ("sb3-zip-renamed-npz", _sb3_renamed, ["policy.npz is a stable-baselines3 model (a pickle) renamed to .npz",
                                           "--trust-model"]),
    ("sha256-mismatch", _tampered, ["policy.npz does not match its metadata policy.json (SHA-256 differs)"]),
    ("json-missing", _without_json, ["policy.json not found: a policy is a .npz with a .json"]),
    ("json-empty", _json_bytes(b""), ["policy.json is not valid JSON: Expecting value"]),
    ("json-garbage", _json_bytes(b"\x00\xff\xfe\x9c binary"), ["policy.json is not valid JSON: 'utf-8' codec"]),
    ("json-no-format", lambda d: _policy(d, edit=lambda m: m.pop("format")),
     ['policy.json is not dockbench policy metadata (expected "format": "dockbench-policy")']),
    ("json-no-observation", lambda d: _policy(d, edit=lambda m: m.pop("observation")),
     ["policy.json: incomplete policy metadata (KeyError: 'observation')"]),
    ("json-weights-not-object", lambda d: _policy(d, edit=lambda m: m.update(weights="policy.npz")),
     ['policy.json: "weights" must be an object with the weights\' sha256 and array shapes, got str']),
]


def run_with_policy(tmp_path: Path, policy: Path, run=run):
    """``dockbench run`` of ``ppo=policy`` on one smoke episode per sea state, in this process."""
    return run(["run", "--suite", "smoke", "--controllers", f"ppo={policy}", "--episodes", "1", "--workers", "0",
                "--out", str(tmp_path / "out"), "--no-report", "--no-progress"], tmp_path)


@pytest.mark.parametrize("name,make,messages", POLICY_CASES, ids=[c[0] for c in POLICY_CASES])
def test_bad_policy_files(tmp_path, name, make, messages):
    policy = make(tmp_path / "policy")
    before = snapshot(tmp_path)
    r = run_with_policy(tmp_path, policy)
    for message in messages:
        assert_clean_failure(r, message)
    assert not (tmp_path / "policy" / MARKER).exists()  # nothing was unpickled
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()
    assert snapshot(tmp_path) == before


def test_policy_pickle_payloads_are_live(tmp_path):
    """The marker check above means something: these payloads do run code once unpickled."""
    d = tmp_path / "zip"
    with zipfile.ZipFile(_sb3_zip(d)) as zf:
        pickle.loads(zf.read("policy.pth"))
    assert (d / MARKER).exists()
    d = tmp_path / "npz"
    path = _policy(d, arrays={"mlp.3.bias": np.array([_Payload(d / MARKER)], dtype=object)})
    with np.load(path, allow_pickle=True) as npz:
        npz["mlp.3.bias"]
    assert (d / MARKER).exists()

def test_out_is_a_file(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("keep me")
    assert_clean_failure(run(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--out", str(f)], tmp_path),
                         "exists and is not a directory")
    assert f.read_text() == "keep me"


def test_resume_with_another_suite(finished_run, tmp_path):
    before = snapshot(finished_run)
    assert_clean_failure(run(["run", "--suite", "paper", "--out", str(finished_run), "--resume"], tmp_path),
                         "was made by suite 'smoke' with other settings")
    assert_clean_failure(run(["run", "--suite", "smoke", "--seed", "9", "--out", str(finished_run), "--resume"],
                             tmp_path), "with other settings")
    assert snapshot(finished_run) == before


def test_truncated_store_on_resume(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(finished_run, copy)
    db = copy / "results.sqlite"
    db.write_bytes(db.read_bytes()[:1000])
    for extra in ("results.sqlite-wal", "results.sqlite-shm"):
        (copy / extra).unlink(missing_ok=True)
    before = snapshot(copy)
    assert_clean_failure(run(["run", "--out", str(copy), "--resume"], tmp_path), "is not a readable dockbench results store")
    assert snapshot(copy) == before


def test_damaged_manifest(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(finished_run, copy)
    (copy / "manifest.json").write_text("{not json")
    assert_clean_failure(run(["run", "--out", str(copy), "--resume"], tmp_path), "manifest.json is not valid JSON")
    assert_clean_failure(run(["check", str(copy), "--thresholds", "x.toml"], tmp_path), "is not valid JSON")
    assert_clean_failure(run(["export", str(copy)], tmp_path), "is not valid JSON")


@pytest.mark.parametrize("part,edit,message", [
    ("manifest.json", lambda d: d["controllers"][0].pop("id"), "'controllers' must be a list of tables with an 'id'"),
    ("manifest.json", lambda d: d.update(suite="x"), "'suite' is not a resolved suite table"),
    ("summary.json", lambda d: d["controllers"].update({"simple-pd": 3}),
     "controllers.simple-pd is not a statistics table"),
], ids=["controller-without-id", "suite-a-string", "group-a-number"])
def test_damaged_run_files_are_one_clear_error(finished_run, tmp_path, part, edit, message):
    """Every reader of a run directory (resume, report, check, export) meets a damaged
    manifest or summary with one line and exit 2, not a KeyError traceback."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(finished_run, copy)
    doc = json.loads((copy / part).read_text())
    edit(doc)
    (copy / part).write_text(json.dumps(doc))
    commands = [["check", str(copy), "--thresholds", "x.toml"], ["export", str(copy), "--format", "markdown"]]
    if part == "manifest.json":
        commands += [["run", "--out", str(copy), "--resume"], ["report", str(copy)]]
    for cmd in commands:
        assert_clean_failure(run(cmd, tmp_path), message)


def test_not_a_run_directory(tmp_path):
    assert_clean_failure(run(["export", str(tmp_path)], tmp_path), "is not a dockbench run directory")
    assert_clean_failure(run(["check", str(tmp_path / "nope"), "--thresholds", "t.toml"], tmp_path),
                         "run directory not found")


def _mount_tmpfs(path: Path, options: str) -> bool:
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True)
    return r.returncode == 0


def test_read_only_output_directory(tmp_path):
    ro = tmp_path / "ro"
    if not _mount_tmpfs(ro, "ro,size=1m"):
        pytest.skip("cannot mount a read-only tmpfs here (needs root)")
    try:
        assert_clean_failure(run(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD",
                                  "--out", str(ro / "out")], tmp_path), "is not writable")
    finally:
        subprocess.run(["umount", "-l", str(ro)])


def test_disk_full_gives_a_clear_error_and_an_intact_store(tmp_path):
    import sqlite3

    tiny = tmp_path / "tiny"
    if not _mount_tmpfs(tiny, "size=256k"):
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        out = tiny / "out"
        r = run(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "300",
                 "--workers", "0", "--out", str(out), "--no-report", "--no-progress"], tmp_path)
        assert_clean_failure(r, "database or disk is full; the episodes stored so far are intact")
        db = sqlite3.connect(out / "results.sqlite")
        try:
            assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            assert db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] > 0
        finally:
            db.close()
        assert not (out / "summary.json").exists()
    finally:
        subprocess.run(["umount", "-l", str(tiny)])


def test_more_bad_run_and_check_options(finished_run, tmp_path):
    """An empty --controllers, a controller name that is no id, and check outputs that cannot be
    written: one line, exit 2, and the run directory as it was (check.json included)."""
    assert_clean_failure(run(["run", "--suite", "smoke", "--controllers", "", "--out", str(tmp_path / "a")],
                             tmp_path), "--controllers is empty")
    assert_clean_failure(run(["run", "--suite", "smoke", "--controllers", f"{UC}:BadlyNamed",
                              "--out", str(tmp_path / "b")], tmp_path),
                         "name 'Bad Name!' is not a controller id (lowercase letters, digits and '-'")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    bounds = tmp_path / "t.toml"
    bounds.write_text("[simple-pd]\nsuccess_rate = { min = 0.1 }\n")
    assert run(["check", str(finished_run), "--thresholds", str(bounds)], tmp_path).returncode == 0
    before = snapshot(finished_run)
    assert_clean_failure(run(["check", str(finished_run), "--thresholds", str(bounds), "--junit",
                              str(tmp_path / "missing" / "j.xml")], tmp_path), "directory")
    assert_clean_failure(run(["check", str(finished_run), "--write-thresholds", str(tmp_path / "w.toml"),
                              "--thresholds", str(bounds)], tmp_path), "--write-thresholds writes a threshold file")
    assert snapshot(finished_run) == before and not (tmp_path / "w.toml").exists()


def test_resume_with_other_settings_names_them(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(finished_run, copy)
    before = snapshot(copy)
    assert_clean_failure(run(["run", "--suite", "smoke", "--episodes", "3", "--out", str(copy), "--resume"], tmp_path),
                         "suite.episodes 2 in the run, 3 now")
    assert snapshot(copy) == before


def test_a_reader_that_goes_away_is_not_an_error(finished_run, tmp_path):
    """`dockbench export RUN --format markdown | head -0`: stdout closed before the table is
    written is no traceback and no exit 1 (which a gate would read as a failed check)."""
    proc = subprocess.Popen([sys.executable, "-m", "dockbench.cli", "export", str(finished_run), "--format", "markdown"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path, env=ENV)
    proc.stdout.close()  # the reader is gone before anything was written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err
