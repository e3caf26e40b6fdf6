"""The recording format, tland render-sequence and tland replay (real processes)."""

import csv
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from onboard.camera import boson640
from onboard.recording import Recording, RecordingError, RecordingWriter, Truth
from protocol.messages import default_pad_info

DATA = Path(__file__).resolve().parents[2] / "data" / "recording_small"


def run(tland_exe, *args, timeout=120):
    return subprocess.run([tland_exe, *args], capture_output=True, text=True, timeout=timeout)


def test_replay_on_the_committed_recording_writes_estimates_and_error_statistics(tland_exe, tmp_path):
    out = tmp_path / "est.csv"
    r = run(tland_exe, "replay", str(DATA), "--method", "imu", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout.strip().splitlines()[-1])
    rows = list(csv.DictReader(open(out)))
    assert list(rows[0].keys()) == ["t_s", "frame", "detected", "mode", "x_m", "y_m", "z_m", "yaw_rad", "n_points", "reason"]
    assert len(rows) == stats["frames"] == len(Recording(DATA))
    assert stats["measurements"] >= len(rows) - 1
    assert {r["mode"] for r in rows} >= {"aruco", "mixed", "blobs"}
    assert stats["horiz_norm_max_m"] < 0.1 and stats["yaw_max_deg"] < 1.0
    assert "mean abs error" in r.stderr  # --json: stdout is the JSON document alone


def test_replay_with_pnp_and_a_missing_frame_keeps_going(tland_exe, tmp_path):
    rec = tmp_path / "rec"
    shutil.copytree(DATA, rec)
    (rec / "frames" / "000003.png").unlink()
    out = tmp_path / "est.csv"
    r = run(tland_exe, "replay", str(rec), "--method", "pnp", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(open(out)))
    assert rows[3]["detected"] == "0" and rows[3]["reason"]
    assert sum(r["detected"] == "1" for r in rows) >= 7


def test_replay_refuses_a_directory_that_is_not_a_recording(tland_exe, tmp_path):
    r = run(tland_exe, "replay", str(tmp_path))
    assert r.returncode == 2 and "camera.json is missing" in r.stderr


def test_render_sequence_writes_a_recording_that_reads_back(tland_exe, tmp_path):
    out = tmp_path / "hover"
    r = run(tland_exe, "render-sequence", "--scenario", "hover", "--out", str(out), "--max-frames", "3", "--seed", "4")
    assert r.returncode == 0, r.stderr
    rec = Recording(out)
    assert len(rec) == 3 and rec.has_truth
    assert rec.pad_info == default_pad_info()
    frames = [img for _, img in rec]
    assert frames[0].dtype == np.uint16 and frames[0].shape == (512, 640)
    assert not np.array_equal(frames[0], frames[1])
    assert rec.meta["seed"] == 4 and "NETD 50 mK" in rec.meta["noise"]
    # same seed, same recording
    out2 = tmp_path / "again"
    run(tland_exe, "render-sequence", "--scenario", "hover", "--out", str(out2), "--max-frames", "3", "--seed", "4")
    assert (out / "telemetry.csv").read_text() == (out2 / "telemetry.csv").read_text()
    assert np.array_equal(Recording(out2).rows()[2].load(), frames[2])


def test_writer_and_reader_round_trip_truth_and_telemetry(tmp_path):
    cam = boson640()
    with RecordingWriter(tmp_path, cam, default_pad_info()) as w:
        w.write(np.full((512, 640), 29000, np.uint16), t_s=0.25, roll_rad=0.01, pitch_rad=-0.02, height_m=3.5,
                truth=Truth(x_m=0.1, y_m=0.2, z_m=-3.4, yaw_rad=1.0))
        w.write(np.full((512, 640), 200, np.uint8), t_s=0.35, roll_rad=0.0, pitch_rad=0.0, height_m=3.6)
    rec = Recording(tmp_path)
    a, b = rec.rows()
    assert (a.t_s, a.roll_rad, a.pitch_rad, a.height_m) == (0.25, 0.01, -0.02, 3.5)
    assert a.truth == Truth(x_m=0.1, y_m=0.2, z_m=-3.4, yaw_rad=1.0)
    assert b.truth is None and b.load().dtype == np.uint8


def test_reader_names_the_broken_part(tmp_path):
    shutil.copytree(DATA, tmp_path / "r")
    (tmp_path / "r" / "telemetry.csv").write_text("t_s,frame\n0,0\n")
    with pytest.raises(RecordingError, match="missing column"):
        Recording(tmp_path / "r")
    (tmp_path / "r" / "pad.json").write_text("{}")
    with pytest.raises(RecordingError, match="pad.json"):
        Recording(tmp_path / "r")
