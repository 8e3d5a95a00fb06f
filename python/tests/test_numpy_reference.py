"""The plain-numpy reference (safetensors + numpy, no Rust) reproduces `leap predict`."""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "leap_numpy_reference.py"
WRENCH = ("fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm")


def wrenches_of(path):
    with open(path, newline="") as f:
        return np.array([[float(r[c]) for c in WRENCH] for r in csv.DictReader(f)])


def load_reference():
    spec = importlib.util.spec_from_file_location("leap_numpy_reference", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_reference_script_reproduces_leap_predict(cli, trained):
    cli.ok("predict", "--model", "model", "--weights", "w.json", "--input", "test.csv", "--out", "pred_ref.csv")
    r = subprocess.run([sys.executable, str(SCRIPT), "model", "w.json", "test.csv", "np.csv"],
                       cwd=trained, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    want = wrenches_of(trained / "pred_ref.csv")
    got = wrenches_of(trained / "np.csv")
    assert got.shape == want.shape
    # f32 precision of a weighted sum: each member's output is float32 (summed in
    # another order by numpy than by the Rust kernels), and adapted weights can be
    # large with cancelling signs, so the error bound scales with
    # sum_i |a_ic| |m_ic|, not with the result: a few float32 epsilons of that.
    ref = load_reference()
    m = ref.NumpyLeap(trained / "model")
    _, poses, _ = ref.read_pose_csv(trained / "test.csv")
    w = ref.load_weights(trained / "w.json")
    scale = np.einsum("kc,knc->nc", np.abs(w), np.abs(m.members(poses).astype(np.float64)))
    err = np.abs(got - want)
    assert np.all(err <= 8 * np.finfo(np.float32).eps * scale + 1e-12), (err / scale).max()
    # And where the weights do not amplify (sum_i |a_ic| |m_ic| within 4x the
    # result), plain relative agreement. How many values that is depends on the
    # fixture's adapted weights (on 2026-12-17's twin: 300 of 1800, one component);
    # it must not be none, or this check would say nothing.
    plain = scale <= 4 * np.abs(want)
    assert plain.any(), f"no value of {want.size} unamplified"
    np.testing.assert_allclose(got[plain], want[plain], rtol=1e-4, atol=1e-9)


def test_reference_members_are_not_all_alike(trained):
    # The check above would pass trivially if members were identical and the
    # weights summed to one; make sure the ensemble really differs per member.
    ref = load_reference()
    m = ref.NumpyLeap(trained / "model")
    _, poses, _ = ref.read_pose_csv(trained / "test.csv")
    members = m.members(poses[:50])
    assert members.shape == (8, 50, 6)
    assert np.ptp(members[:, :, 2], axis=0).max() > 1e-4
