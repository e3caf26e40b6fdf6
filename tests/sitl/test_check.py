"""``tland onboard check`` against the real autopilots: ArduCopter 4.5.7 SITL (``../shared/sitl/ardupilot``)
and PX4 v1.15.4 SIH (``../shared/sitl/px4``).

Each SITL runs in its own network namespace (it binds its TCP ports on every interface), started
with ``-w`` (stored parameters wiped) from ArduPilot's ``copter.parm`` plus the parameters a test
lists; something connects to SERIAL0 (5760) first, because SITL waits for that before it runs,
then the check talks to SERIAL1 (5762), the companion's port. PX4 starts from a fresh working
directory (and a private /tmp, where it keeps its instance lock) and sends its companion link to UDP 14540 (tland's default URL). Without the SITL
builds the tests skip with the reason; under CI=true they fail.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from sim.sitl.arducopter import gnss_denied_params
from sim.sitl.paths import SitlMissing, arducopter_binary, arducopter_defaults, in_ci, px4_archive

REPO = Path(__file__).resolve().parents[2]
COMPANION_URL = "tcp:127.0.0.1:5762"
# what onboard/README.md tells an integrator to set on ArduCopter for --mode autopilot with --radar mavlink
# (SITL's rangefinder stands for the fitted one), and for flying GNSS-denied on tland's vision position
AUTOPILOT_MODE_PARAMS = {"RNGFND1_TYPE": 100, "RNGFND1_MAX_CM": 4000, "PLND_ENABLED": 1, "PLND_TYPE": 1}
GNSS_DENIED_PARAMS = gnss_denied_params()  # the README's GNSS-denied table, as flown in test_gnss_denied.py

# Runs inside the namespace: SITL, the SERIAL0 connection, then each check as its own process.
INNER = textwrap.dedent("""
    import ctypes, json, signal, socket, subprocess, sys, time
    binary, defaults, workdir, checks = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])

    def die_with_parent():
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: no SITL outlives the test

    log = open(workdir + "/arducopter.log", "w")
    ap = subprocess.Popen([binary, "--model", "quad", "-w", "--defaults", defaults, "-I0",
                           "--home", "48.0803,11.638,520,0"], cwd=workdir, stdout=log, stderr=subprocess.STDOUT,
                          stdin=subprocess.DEVNULL, preexec_fn=die_with_parent)
    results = []
    try:
        t_end = time.monotonic() + 30
        while True:
            try:
                serial0 = socket.create_connection(("127.0.0.1", 5760), timeout=1)
                break
            except OSError:
                if time.monotonic() > t_end or ap.poll() is not None:
                    raise SystemExit("ArduCopter SITL did not listen on 5760")
                time.sleep(0.1)
        for args in checks:
            p = subprocess.run([sys.executable, "-m", "tland.cli", "onboard", "check", *args],
                               capture_output=True, text=True, timeout=120)
            results.append({"args": args, "rc": p.returncode, "stdout": p.stdout, "stderr": p.stderr})
    finally:
        ap.terminate()
        try:
            ap.wait(5)
        except subprocess.TimeoutExpired:
            ap.kill()
    print(json.dumps(results))
""")


# PX4: the daemon in a fresh working directory, each step a check or a ``px4-param set`` to the daemon.
INNER_PX4 = textwrap.dedent("""
    import ctypes, json, os, signal, subprocess, sys, time
    root, workdir, steps = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    work = os.path.join(workdir, "px4")
    os.makedirs(work)
    os.symlink(os.path.relpath(os.path.join(root, "px4-sitl-sih", "etc"), work), os.path.join(work, "etc"))
    # PX4 keeps its instance lock and socket in /tmp: a private /tmp (this mount namespace's own), so
    # another PX4 on this machine does not make this one "already running"; the test's folder is
    # mounted back at its own path inside it
    # (and so is the repository with its virtualenv, when the clone itself lives under /tmp, as in CI)
    dirs = [workdir] + [d for d in os.environ.get("TLAND_KEEP_DIRS", "").split(os.pathsep) if d]
    dirs = [d for d in dict.fromkeys(dirs) if os.path.realpath(d).startswith("/tmp/")]
    keep = {d: os.open(d, os.O_RDONLY | os.O_DIRECTORY) for d in dirs}
    subprocess.run(["mount", "-t", "tmpfs", "tmpfs", "/tmp"], check=True)
    libc = ctypes.CDLL(None, use_errno=True)
    for d, fd in keep.items():
        os.makedirs(d, exist_ok=True)
        if libc.mount(f"/proc/self/fd/{fd}".encode(), d.encode(), None, 4096, None) != 0:  # MS_BIND
            raise OSError(ctypes.get_errno(), f"bind-mounting {d} into the private /tmp")
    os.chdir(work)
    log = open(os.path.join(workdir, "px4.log"), "w")
    bin_dir = os.path.join(root, "px4-sitl-sih", "bin")

    def die_with_parent():
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)

    env = {**os.environ, "PX4_SYS_AUTOSTART": "10040", "PX4_SIMULATOR": "sihsim", "PX4_SIM_MODEL": "sihsim_quadx",
           "PX4_HOME_LAT": "48.0803", "PX4_HOME_LON": "11.638", "PX4_HOME_ALT": "520"}
    px4 = subprocess.Popen([os.path.join(bin_dir, "px4"), "-d"], env=env, stdout=log,
                           stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, preexec_fn=die_with_parent)
    results = []
    try:
        for step in steps:
            if step[0] == "param":
                p = subprocess.run([os.path.join(bin_dir, "px4-param"), "set", step[1], step[2]],
                                   capture_output=True, text=True, timeout=30)
            else:
                p = subprocess.run([sys.executable, "-m", "tland.cli", "onboard", "check", *step[1:]],
                                   capture_output=True, text=True, timeout=120)
            results.append({"args": step, "rc": p.returncode, "stdout": p.stdout, "stderr": p.stderr})
    finally:
        px4.terminate()
        try:
            px4.wait(10)
        except subprocess.TimeoutExpired:
            px4.kill()
    print(json.dumps(results))
""")


def require(what) -> None:
    try:
        what()
    except SitlMissing as exc:
        if in_ci():
            pytest.fail(f"CI=true and {exc}")
        pytest.skip(str(exc))


def require_netns() -> None:
    if shutil.which("unshare") is None or shutil.which("ip") is None or os.geteuid() != 0:
        why = "a SITL runs in a private network namespace: needs root, unshare(1) and ip(8)"
        if in_ci():
            pytest.fail(f"CI=true and {why}")
        pytest.skip(why)


def require_sitl() -> None:
    require(arducopter_binary)
    require(arducopter_defaults)
    require_netns()


def in_netns(tmp_path: Path, script: str, *args: str) -> list[dict]:
    """``script ARGS`` in a private network (and mount) namespace; its last stdout line is the JSON result."""
    inner = tmp_path / "inner.py"
    inner.write_text(script)
    cmd = ["unshare", "-n", "-m", "--", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", sys.executable, str(inner), *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240, cwd=REPO,
                       env={**os.environ, "PYTHONPATH": str(REPO), "TLAND_KEEP_DIRS": str(REPO)})
    logs = "".join(f"\n--- {f.name} ---\n{f.read_text(errors='replace')[-2000:]}" for f in tmp_path.glob("*.log"))
    assert p.returncode == 0, f"SITL run failed: {p.stderr[-3000:]}{logs}"
    return json.loads(p.stdout.strip().splitlines()[-1])


def run_checks(tmp_path: Path, params: dict[str, float], *checks: list[str]) -> list[dict]:
    """Fresh SITL with ``params`` over copter.parm, then ``tland onboard check ARGS`` for each of ``checks``."""
    require_sitl()
    defaults = str(arducopter_defaults())
    if params:
        extra = tmp_path / "tland.parm"
        extra.write_text("".join(f"{k} {v:.10g}\n" for k, v in params.items()))
        defaults += f",{extra}"
    return in_netns(tmp_path, INNER, str(arducopter_binary()), defaults, str(tmp_path), json.dumps(list(checks)))


def params_of(result: dict) -> dict[str, dict]:
    return {row["name"]: row for row in json.loads(result["stdout"])["params"]}


@pytest.mark.slow
def test_stock_arducopter_needs_precision_landing_and_a_rangefinder_for_autopilot_mode(tmp_path):
    auto, own = run_checks(tmp_path, {},
                           ["--mavlink", COMPANION_URL, "--mode", "autopilot", "--json"],
                           ["--mavlink", "tcp://127.0.0.1:5762", "--mode", "own", "--radar", "/dev/ttyACM1"])
    assert auto["rc"] == 1, auto
    rep = json.loads(auto["stdout"])
    assert rep["autopilot"] == "ardupilot" and rep["firmware"] == "4.5.7" and rep["ok"] is False
    p = params_of(auto)
    assert (p["PLND_ENABLED"]["current"], p["PLND_ENABLED"]["status"]) == (0, "SET")
    assert (p["PLND_TYPE"]["current"], p["PLND_TYPE"]["status"]) == (0, "SET")
    assert (p["PLND_EST_TYPE"]["current"], p["PLND_EST_TYPE"]["status"]) == (1, "OK")
    assert (p["RNGFND1_TYPE"]["current"], p["RNGFND1_TYPE"]["status"]) == (0, "SET")
    assert (p["RNGFND1_MAX_CM"]["current"], p["RNGFND1_MAX_CM"]["status"]) == (700, "SET")
    assert p["RNGFND1_MAX"]["status"] == "N/A"  # 4.6's name
    assert rep["to_set"] == {"RNGFND1_MAX_CM": 4000, "PLND_ENABLED": 1, "PLND_TYPE": 1}
    streams = {s["message"]: s["ok"] for s in rep["streams"]}
    assert streams == {"ATTITUDE": True, "DISTANCE_SENSOR": False}  # no rangefinder configured
    # own guidance with tland's own radar: stock ArduCopter is ready (GUID_TIMEOUT 3 s, FS_GCS off)
    assert own["rc"] == 0, own["stdout"] + own["stderr"]
    assert "ArduPilot 4.5.7 on tcp://127.0.0.1:5762" in own["stdout"] and "ready for tland" in own["stdout"]
    assert "GUID_TIMEOUT" in own["stdout"] and "PLND" not in own["stdout"]


@pytest.mark.slow
def test_arducopter_set_up_as_the_readme_says_passes(tmp_path):
    auto, denied = run_checks(tmp_path, {**AUTOPILOT_MODE_PARAMS, **GNSS_DENIED_PARAMS},
                              ["--mavlink", COMPANION_URL, "--mode", "autopilot", "--json"],
                              ["--mavlink", COMPANION_URL, "--mode", "own", "--gnss-denied", "--json"])
    assert auto["rc"] == 0, auto["stdout"]
    rep = json.loads(auto["stdout"])
    assert rep["ok"] and all(s["ok"] for s in rep["streams"])  # DISTANCE_SENSOR from SITL's rangefinder, facing down
    assert denied["rc"] == 0, denied["stdout"]
    p = params_of(denied)
    assert {n: p[n]["current"] for n in GNSS_DENIED_PARAMS} == GNSS_DENIED_PARAMS
    assert {p[n]["status"] for n in GNSS_DENIED_PARAMS} == {"OK"}


@pytest.mark.slow
def test_px4_needs_an_offboard_loss_action_and_passes_once_it_is_set(tmp_path):
    require(px4_archive)
    require_netns()
    subprocess.run(["tar", "-xJf", str(px4_archive()), "-C", str(tmp_path)], check=True)
    # the default URL (udpin:0.0.0.0:14540); SIH sends ATTITUDE only once its estimator runs, ~30 s after boot
    check_own = ["check", "--mode", "own", "--json", "--timeout", "30", "--stream-timeout", "90"]
    before, set_, after, auto = in_netns(tmp_path, INNER_PX4, str(tmp_path), str(tmp_path), json.dumps([
        check_own, ["param", "COM_OBL_RC_ACT", "5"], check_own,
        ["check", "--mavlink", "udpin://0.0.0.0:14540", "--mode", "autopilot", "--json"]]))
    assert before["rc"] == 1, before
    rep = json.loads(before["stdout"])
    assert rep["autopilot"] == "px4" and rep["firmware"] == "1.15.4"
    p = params_of(before)
    assert (p["COM_OBL_RC_ACT"]["current"], p["COM_OBL_RC_ACT"]["status"]) == (0, "SET")  # PX4's default: Position
    assert (p["COM_OF_LOSS_T"]["current"], p["COM_OF_LOSS_T"]["status"]) == (1.0, "OK")
    assert p["COM_RC_IN_MODE"]["current"] == 1  # an INT32, decoded from PX4's bytewise encoding
    assert p["MAV_1_CONFIG"]["status"] == "N/A"  # no serial ports in SITL
    assert rep["to_set"] == {"COM_OBL_RC_ACT": 5}
    assert {s["message"]: s["ok"] for s in rep["streams"]} == {"ATTITUDE": True, "DISTANCE_SENSOR": True}
    assert set_["rc"] == 0, set_
    assert after["rc"] == 0, after["stdout"]
    assert params_of(after)["COM_OBL_RC_ACT"]["current"] == 5
    assert auto["rc"] == 0, auto["stdout"]  # PX4's precision-landing defaults suit tland
    assert {n: r["status"] for n, r in params_of(auto).items() if n.startswith("PLD_")} == {
        "PLD_BTOUT": "OK", "PLD_HACC_RAD": "OK", "PLD_SRCH_ALT": "OK", "PLD_SRCH_TOUT": "INFO", "PLD_MAX_SRCH": "INFO"}
