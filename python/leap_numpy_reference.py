"""LEAP inference in plain numpy: a model bundle is ordinary tensors.

Reproduces `leap predict` from `model.safetensors` and the weights JSON of
`leap adapt`, with numpy and the `safetensors` package only (no Rust, no
`leap` module), so that PyTorch users can see and reuse every number:

    python leap_numpy_reference.py MODEL_DIR WEIGHTS.json POSES.csv OUT.csv

The computation, as in crates/leap-method (bundle.rs, features.rs, predict.rs):

1. features of a pose `(p, q)`: `[px, py, pz, r00, r10, r20, r01, r11, r21]`,
   the translation and the first two columns of the rotation matrix of the
   unit quaternion `q = (qw, qx, qy, qz)`, then the servo angle if the model
   has one; in float64, standardised with `normalisation.input_mean/std`, then
   rounded to float32;
2. for each ensemble member i with latent centroid `z_i`
   (`ensemble.centroids[i]`): the wrench predictor, an `nn.Sequential` of
   Linear layers (`predictor.{2j}.weight` is `[out, in]`) with ReLU (or SiLU,
   per `model.json`'s `activation`) between them, on `[features, z_i]`, in
   float32; its output times `normalisation.wrench_std` plus `wrench_mean`;
3. the prediction per component c: `sum_i weights[i][c] * member_i[c]`, in float64.

The Rust kernels sum in another order, so the results agree to float32
rounding (relative ~1e-5), not bit for bit.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file

POSE_COLUMNS = ["px_m", "py_m", "pz_m", "qw", "qx", "qy", "qz"]
WRENCH_COLUMNS = ["fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm"]


def rotation_columns(q_wxyz: np.ndarray) -> np.ndarray:
    """First two columns of the rotation matrices of unit quaternions (N, 4) -> (N, 6)."""
    w, x, y, z = (q_wxyz[:, k] for k in range(4))
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r20 = 2 * (x * z - w * y)
    r01 = 2 * (x * y - w * z)
    r11 = 1 - 2 * (x * x + z * z)
    r21 = 2 * (y * z + w * x)
    return np.stack([r00, r10, r20, r01, r11, r21], axis=1)


def pose_features(poses: np.ndarray, servo_rad: np.ndarray | None = None) -> np.ndarray:
    """Model inputs (N, 9 [+1]) of poses (N, 7) `px, py, pz, qw, qx, qy, qz`, float64."""
    poses = np.asarray(poses, dtype=np.float64)
    q = poses[:, 3:7]
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    parts = [poses[:, 0:3], rotation_columns(q)]
    if servo_rad is not None:
        parts.append(np.asarray(servo_rad, dtype=np.float64)[:, None])
    return np.concatenate(parts, axis=1)


class NumpyLeap:
    """A LEAP bundle loaded with safetensors into numpy arrays."""

    def __init__(self, model_dir: str | Path):
        model_dir = Path(model_dir)
        self.meta = json.loads((model_dir / "model.json").read_text())
        self.tensors = load_file(str(model_dir / "model.safetensors"))
        self.activation = self.meta["activation"]
        n_layers = len(self.meta["predictor_sizes"]) - 1
        self.layers = [
            (self.tensors[f"predictor.{2 * j}.weight"], self.tensors[f"predictor.{2 * j}.bias"])
            for j in range(n_layers)
        ]
        self.centroids = self.tensors["ensemble.centroids"]
        self.extra_dim = self.meta["extra_dim"]

    def _act(self, h: np.ndarray) -> np.ndarray:
        if self.activation == "relu":
            return np.maximum(h, np.float32(0))
        if self.activation == "silu":
            return h / (np.float32(1) + np.exp(-h))
        raise ValueError(f"model.json: unknown activation {self.activation!r}")

    def members(self, poses: np.ndarray, servo_rad: np.ndarray | None = None) -> np.ndarray:
        """Wrenches of every ensemble member (K, N, 6), physical units, float32."""
        if (servo_rad is None) != (self.extra_dim == 0):
            raise ValueError("servo_rad must be given exactly when the model has an extra input")
        raw = pose_features(poses, servo_rad)
        mean = self.tensors["normalisation.input_mean"].astype(np.float64)
        std = self.tensors["normalisation.input_std"].astype(np.float64)
        x = ((raw - mean) / std).astype(np.float32)
        w_std = self.tensors["normalisation.wrench_std"]
        w_mean = self.tensors["normalisation.wrench_mean"]
        out = []
        for z in self.centroids:
            h = np.concatenate([x, np.broadcast_to(z, (x.shape[0], z.shape[0]))], axis=1)
            for j, (w, b) in enumerate(self.layers):
                h = h @ w.T + b
                if j + 1 < len(self.layers):
                    h = self._act(h)
            out.append(h * w_std + w_mean)
        return np.stack(out)

    def predict(self, poses: np.ndarray, weights: np.ndarray, servo_rad: np.ndarray | None = None) -> np.ndarray:
        """Adapted wrenches (N, 6), float64: `sum_i weights[i, c] * member_i[:, c]`."""
        weights = np.asarray(weights, dtype=np.float64)
        m = self.members(poses, servo_rad).astype(np.float64)
        if weights.shape != (m.shape[0], 6):
            raise ValueError(f"weights: expected shape ({m.shape[0]}, 6), got {weights.shape}")
        return np.einsum("kc,knc->nc", weights, m)


def load_weights(path: str | Path) -> np.ndarray:
    """The (K, 6) weights of a `leap adapt` JSON file."""
    return np.asarray(json.loads(Path(path).read_text())["weights"], dtype=np.float64)


def read_pose_csv(path: str | Path) -> tuple[list[dict], np.ndarray, np.ndarray | None]:
    """Rows (as dicts), poses (N, 7) and servo angles (or None) of a dataset CSV."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    poses = np.array([[float(r[c]) for c in POSE_COLUMNS] for r in rows], dtype=np.float64)
    servo = None
    if rows and "servo_rad" in rows[0]:
        servo = np.array([float(r["servo_rad"]) for r in rows], dtype=np.float64)
    return rows, poses, servo


def main(argv: list[str]) -> int:
    if len(argv) != 5:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    model_dir, weights_path, poses_path, out_path = argv[1:]
    model = NumpyLeap(model_dir)
    rows, poses, servo = read_pose_csv(poses_path)
    pred = model.predict(poses, load_weights(weights_path), servo if model.extra_dim else None)
    with open(out_path, "w", newline="") as f:
        fields = ["t_s", *POSE_COLUMNS, *WRENCH_COLUMNS, "specimen", "damage"]
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r, p in zip(rows, pred):
            r = dict(r)
            r.update({c: repr(float(v)) for c, v in zip(WRENCH_COLUMNS, p)})
            w.writerow(r)
    print(f"predicted {len(rows)} wrenches -> {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
