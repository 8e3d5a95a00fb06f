"""The `leap` module against the `leap` CLI: same numbers, same error messages."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

import leap

F32 = dict(rtol=2e-5, atol=1e-6)


def read_csv_columns(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows


def segment_arrays(path):
    segs = leap.read_dataset(path)
    poses = np.concatenate([s["poses"] for s in segs])
    wrenches = np.concatenate([s["wrenches"] for s in segs])
    return segs, poses, wrenches


def test_import_and_module_layout():
    assert isinstance(leap.__version__, str)
    assert callable(leap.sim.record)
    r = subprocess.run([sys.executable, "-c", "import leap.sim; print(leap.sim.record.__name__)"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "record", r.stderr
    assert issubclass(leap.LeapError, Exception)


def test_read_dataset_matches_the_csv(trained):
    segs = leap.read_dataset(trained / "window.csv")
    assert len(segs) == 1
    s = segs[0]
    rows = read_csv_columns(trained / "window.csv")
    assert s["poses"].shape == (len(rows), 7) and s["wrenches"].shape == (len(rows), 6)
    assert s["specimen"] == rows[0]["specimen"] and s["damage"] == "VC C3"
    assert s["servo_rad"] is None
    want = np.array([[float(r[c]) for c in ("px_m", "py_m", "pz_m", "qw", "qx", "qy", "qz")] for r in rows])
    np.testing.assert_array_equal(s["poses"], want)
    np.testing.assert_array_equal(s["t_s"], [float(r["t_s"]) for r in rows])
    # The binary form of the same data reads back the same.
    bin_segs = leap.read_dataset(trained / "train" / "vca1.leapbin")
    assert bin_segs[0]["damage"] == "VC A1" and bin_segs[0]["poses"].shape[1] == 7
    # A folder, as the CLI's --data.
    assert len(leap.read_dataset(trained / "train")) == 3


def test_predict_equals_leap_predict(cli, trained):
    model = leap.Model.load(trained / "model")
    assert model.ensemble_size == 8 and not model.has_servo and model.damage_dim == 54
    weights = leap.Weights.load(trained / "w.json")
    assert weights.members == 8 and weights.model_fingerprint == model.fingerprint
    cli.ok("predict", "--model", "model", "--weights", "w.json", "--input", "test.csv", "--out", "pred.csv")
    rows = read_csv_columns(trained / "pred.csv")
    want = np.array([[float(r[c]) for c in ("fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm")] for r in rows])
    _, poses, _ = segment_arrays(trained / "test.csv")
    got = model.predict(poses, weights)
    assert got.shape == want.shape and got.dtype == np.float64
    np.testing.assert_allclose(got, want, **F32)
    # Lists are accepted (converted to float64): the same numbers as the array of
    # the same rows. (Against the CLI's rows a 3-row batch may differ by more than
    # F32: another batch size takes other matmul kernels, and adapted weights with
    # cancelling signs amplify that; the full batch above is the CLI comparison.)
    np.testing.assert_array_equal(model.predict(poses[:3].tolist(), weights), model.predict(poses[:3], weights))


def test_adapt_equals_leap_adapt(cli, trained, tmp_path):
    """The guarded adaptation, as `leap adapt --force` in the fixture: same weights,
    same verdict, same file; and the posterior's std equals `leap predict`'s columns."""
    model = leap.Model.load(trained / "model")
    _, poses, wrenches = segment_arrays(trained / "window.csv")
    w = model.adapt(poses, wrenches, force=True)
    cli_w = json.loads((trained / "w.json").read_text())
    np.testing.assert_allclose(w.weights, np.array(cli_w["weights"]), rtol=1e-4, atol=1e-6)
    assert w.verdict == cli_w["verdict"] and w.has_posterior
    rep = w.report
    assert rep["samples"] == len(poses) and rep["verdict"] == cli_w["verdict"]
    assert rep["forced"] == cli_w["judgement"]["forced"]
    assert list(rep["accepted"]) == [c["accepted"] for c in cli_w["judgement"]["components"]]
    assert np.all(np.isfinite(rep["condition_number"])) and rep["ridge_lambda"].shape == (6,)
    # Saved in the CLI's format: the CLI predicts with it as with its own.
    w.save(tmp_path / "py.json")
    saved = json.loads((tmp_path / "py.json").read_text())
    assert set(saved) == set(cli_w) and saved["model_fingerprint"] == cli_w["model_fingerprint"]
    again = leap.Weights.load(tmp_path / "py.json")
    assert again.report is None and again.verdict == w.verdict
    # serde_json's default float parsing is correct to ~1 ulp, not always bit-exact.
    np.testing.assert_allclose(again.weights, w.weights, rtol=1e-15, atol=0)

    cli.ok("predict", "--model", "model", "--weights", "w.json", "--input", "test.csv", "--out", "pred_std.csv")
    rows = read_csv_columns(trained / "pred_std.csv")
    std_cols = ("fx_std_n", "fy_std_n", "fz_std_n", "tx_std_nm", "ty_std_nm", "tz_std_nm")
    want_std = np.array([[float(r[c]) for c in std_cols] for r in rows])
    _, test_poses, _ = segment_arrays(trained / "test.csv")
    mean, std = model.predict(test_poses, leap.Weights.load(trained / "w.json"), return_std=True)
    np.testing.assert_allclose(mean, model.predict(test_poses, again), **F32)
    np.testing.assert_allclose(std, want_std, **F32)
    assert np.all(std > 0)


def test_adapt_refuses_what_leap_adapt_refuses(cli, trained, tmp_path):
    """A window that cannot support new weights raises, as `leap adapt` exits non-zero
    without writing; `force=True` returns the candidate with the refusal verdict."""
    model = leap.Model.load(trained / "model")
    _, poses, wrenches = segment_arrays(trained / "window.csv")
    with open(trained / "window.csv") as f:
        head = [next(f) for _ in range(3)]
    (tmp_path / "two.csv").write_text("".join(head))
    out = tmp_path / "never.json"
    msg = cli.fails("adapt", "--model", "model", "--window", str(tmp_path / "two.csv"), "--out", str(out))
    assert "insufficient_excitation" in msg and not out.exists()
    with pytest.raises(leap.LeapError, match="verdict insufficient_excitation"):
        model.adapt(poses[:2], wrenches[:2])
    forced = model.adapt(poses[:2], wrenches[:2], force=True)
    assert forced.verdict == "insufficient_excitation" and forced.report["forced"]
    # With the weights in use given (`--previous`), the same judgement as the CLI's.
    cli.ok("adapt", "--model", "model", "--window", "window.csv", "--previous", "w.json", "--force",
           "--out", str(tmp_path / "again.json"))
    cli_again = json.loads((tmp_path / "again.json").read_text())
    again = model.adapt(poses, wrenches, previous=leap.Weights.load(trained / "w.json"), force=True)
    assert again.verdict == cli_again["verdict"]
    np.testing.assert_allclose(again.weights, np.array(cli_again["weights"]), rtol=1e-4, atol=1e-6)


def test_sim_record_equals_leap_sim_record(cli):
    cli.ok("sim", "record", "--damage", "HC B3", "--specimen-seed", "4", "--seconds", "1.5", "--seed", "7",
           "--out", "rec.csv")
    rows = read_csv_columns(cli.cwd / "rec.csv")
    r = leap.sim.record(damage="HC B3", specimen_seed=4, seconds=1.5, seed=7)
    header = list(rows[0].keys())
    assert [k for k in r if k in header] == header
    assert r["specimen"] == rows[0]["specimen"] == "sim-4" and r["damage"] == rows[0]["damage"]
    for c in header:
        if c in ("specimen", "damage"):
            continue
        # The CSV holds shortest round-trip decimals: equal to the last bit.
        np.testing.assert_array_equal(r[c], [float(x[c]) for x in rows], err_msg=c)
    other = leap.sim.record(damage="HC B3", specimen_seed=4, seconds=1.5, seed=8)
    assert not np.array_equal(other["fx_n"], r["fx_n"])


def test_errors_carry_the_cli_messages(cli, trained, tmp_path):
    missing = tmp_path / "nope"
    want = cli.fails("predict", "--model", str(missing), "--weights", "w.json", "--input", "test.csv", "--out", "x.csv")
    with pytest.raises(leap.LeapError) as e:
        leap.Model.load(missing)
    assert str(e.value) == want

    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    want = cli.fails("predict", "--model", "model", "--weights", str(bad), "--input", "test.csv", "--out", "x.csv")
    with pytest.raises(leap.LeapError) as e:
        leap.Weights.load(bad)
    assert str(e.value) == want

    want = cli.fails("train", "--data", str(tmp_path / "missing.leapbin"), "--out", "m")
    with pytest.raises(leap.LeapError) as e:
        leap.read_dataset(tmp_path / "missing.leapbin")
    assert str(e.value) == want

    # The library's part of a flag error is the CLI's, after the flag's name.
    want = cli.fails("sim", "record", "--damage", "VC Z9", "--out", "z.csv")
    with pytest.raises(leap.LeapError) as e:
        leap.sim.record(damage="VC Z9", seconds=1)
    assert want.startswith('--damage "VC Z9": ')
    assert str(e.value) == 'damage="VC Z9": ' + want[len('--damage "VC Z9": '):]

    model = leap.Model.load(trained / "model")
    w = leap.Weights.load(trained / "w.json")
    poses = leap.read_dataset(trained / "test.csv")[0]["poses"][:5].copy()
    with pytest.raises(ValueError, match=r"poses: expected an \(N, 7\) array"):
        model.predict(poses[:, :6], w)
    poses[2, 3] = 2.0
    with pytest.raises(leap.LeapError, match=r"poses: row 3, column `qw,qx,qy,qz`.*not a unit quaternion"):
        model.predict(poses, w)
    poses[2, 3] = 1.0
    poses[2, 0] = np.nan
    with pytest.raises(leap.LeapError, match="non-finite value"):
        model.predict(poses, w)
    with pytest.raises(leap.LeapError, match="servo angle"):
        model.predict(poses[[0, 1]], w, servo=np.zeros(2))
    with pytest.raises(ValueError, match="wrenches: 4 rows, but poses has 5"):
        model.adapt(poses, np.zeros((4, 6)))
