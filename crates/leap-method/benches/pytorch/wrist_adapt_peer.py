"""PyTorch peer of the six-actuator adaptation step (benches/wrist_adapt.rs runs it).

The same step as `leap_method::adapt_multi` with the paper's plain least squares:
A actuators x K ensemble members evaluated on N window samples with a 12-h-h-h-6 ReLU
wrench predictor (the latent enters only the first layer, so its pose part is shared),
every member's wrench carried into the common frame (f' = R f, tau' = R tau + p x f'),
then per wrench component the Gram matrix of the N x (A K) matrix in float64, its
symmetric eigendecomposition and the weights. Weights and inputs are random: only the
time matters. Prints one JSON line with the median times of `--reps` runs.
"""

import argparse
import json
import time

import torch


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=6000)
    ap.add_argument("--k", type=int, default=30)
    ap.add_argument("--actuators", type=int, default=6)
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--layers", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--device", default="cpu")
    a = ap.parse_args()
    if a.threads > 0:
        torch.set_num_threads(a.threads)
    dev = torch.device(a.device)
    g = torch.Generator().manual_seed(0)
    f, l, h, n, k, na = 9, 3, a.hidden, a.n, a.k, a.actuators
    w1 = (torch.randn(h, f + l, generator=g) * 0.3).to(dev)
    b1 = torch.zeros(h, device=dev)
    hidden = [((torch.randn(h, h, generator=g) / h**0.5).to(dev), torch.zeros(h, device=dev))
              for _ in range(a.layers - 1)]
    wo = (torch.randn(6, h, generator=g) / h**0.5).to(dev)
    bo = torch.zeros(6, device=dev)
    z = torch.randn(k, l, generator=g).to(dev)
    x = torch.randn(na * n, f, generator=g).to(dev)
    q = torch.randn(na * n, 4, generator=g)
    q = q / q.norm(dim=1, keepdim=True)
    rot = quat_to_matrix(q).to(dev)
    pos = (torch.randn(na * n, 3, generator=g) * 0.05).to(dev)
    targets = torch.randn(n, 6, generator=g, dtype=torch.float64).to(dev)

    def step():
        t0 = time.perf_counter()
        with torch.no_grad():
            first = x @ w1[:, :f].T + b1                      # (A N, h)
            shift = z @ w1[:, f:].T                           # (K, h)
            act = torch.relu(first.unsqueeze(0) + shift.unsqueeze(1))  # (K, A N, h)
            for w, b in hidden:
                act = torch.relu(act @ w.T + b)
            out = act @ wo.T + bo                             # (K, A N, 6)
            force = torch.einsum("sij,ksj->ksi", rot, out[..., :3])
            torque = torch.einsum("sij,ksj->ksi", rot, out[..., 3:]) + torch.cross(
                pos.unsqueeze(0).expand_as(force), force, dim=2)
            carried = torch.cat([force, torque], dim=2)       # (K, A N, 6)
            # Columns (actuator, member): (N, A K, 6).
            y = carried.reshape(k, na, n, 6).permute(2, 1, 0, 3).reshape(n, na * k, 6)
        if dev.type == "cuda":
            torch.cuda.synchronize()
        t1 = time.perf_counter()
        with torch.no_grad():
            yd = y.to(torch.float64).permute(2, 0, 1).contiguous()  # (6, N, A K)
            weights = []
            for c in range(6):
                yc = yd[c]
                gm = yc.T @ yc
                bv = yc.T @ targets[:, c]
                lam, v = torch.linalg.eigh(gm)
                weights.append(v @ ((v.T @ bv) / lam.clamp_min(1e-300)))
            wts = torch.stack(weights, dim=1)
        if dev.type == "cuda":
            torch.cuda.synchronize()
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1, float(wts.abs().sum())

    step()
    fw, so = [], []
    for _ in range(a.reps):
        a_s, b_s, _ = step()
        fw.append(a_s)
        so.append(b_s)
    med = lambda v: sorted(v)[len(v) // 2]
    tot = [p + s for p, s in zip(fw, so)]
    print(json.dumps({
        "torch": torch.__version__,
        "device": a.device,
        "threads": torch.get_num_threads(),
        "n": n, "k": k, "actuators": na, "hidden": h,
        "forward_s": med(fw), "solve_s": med(so), "total_s": med(tot),
    }))


def quat_to_matrix(q):
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], dim=1).reshape(-1, 3, 3)


if __name__ == "__main__":
    main()
