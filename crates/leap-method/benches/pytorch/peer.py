"""PyTorch peer of the leap-method benches, timed in the same run as the Rust ones.

The Rust benches (`cargo bench -p leap-method --bench adapt|train`) run this script when a
Python with torch is available (`LEAP_TORCH_PYTHON`, else `python3`), so that every speed
ratio they print compares two implementations on the same machine at the same moment,
never against a figure from another day. It prints one JSON object per line.

Steps, mirroring the Rust code:
  adapt  : ensemble forward of N poses through the wrench predictor at each of K latent
           centroids (input: 9 pose features + 3 latent), then one least-squares solve
           per wrench component over the K member predictions (torch.linalg.lstsq).
  train  : one AdamW step of a 12-h...-6 ReLU MLP on a batch of B samples (MSE loss),
           reported as samples per second.
  matmul : a large square f32 product (torch.mm, MKL here), so that the Rust benches can
           set their floors at the better of their own and PyTorch's best matmul rate.
"""

import argparse
import json
import time

import torch


def mlp(sizes):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes):
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def bench_adapt(hidden, layers, n, k, reps):
    torch.manual_seed(0)
    net = mlp([12] + [hidden] * layers + [6]).eval()
    feats = torch.randn(n, 9)
    centroids = torch.randn(k, 3)
    y = torch.randn(n, 6)
    times = []
    with torch.no_grad():
        for _ in range(reps + 1):
            t0 = time.perf_counter()
            x = torch.cat(
                [feats.unsqueeze(1).expand(n, k, 9), centroids.unsqueeze(0).expand(n, k, 3)],
                dim=2,
            ).reshape(n * k, 12)
            members = net(x).reshape(n, k, 6)
            # One least squares per wrench component: (N, K) members -> (N,) reference.
            a = members.permute(2, 0, 1)  # (6, N, K), f32 as PyTorch users run it
            w = torch.linalg.lstsq(a, y.t().unsqueeze(2)).solution
            times.append(time.perf_counter() - t0)
    assert w.shape == (6, k, 1)
    return {"step": "adapt", "hidden": hidden, "layers": layers, "n": n, "k": k,
            "median_s": median(times[1:]), "min_s": min(times[1:])}


def bench_matmul(n, reps):
    a = torch.full((n, n), 0.5)
    b = torch.full((n, n), 0.25)
    c = torch.mm(a, b)
    best = 0.0
    for _ in range(reps):
        t0 = time.perf_counter()
        torch.mm(a, b, out=c)
        best = max(best, 2.0 * n ** 3 / (time.perf_counter() - t0) / 1e9)
    return {"step": "matmul", "n": n, "gflops": best}


def bench_train(hidden, layers, batch, steps):
    torch.manual_seed(0)
    net = mlp([12] + [hidden] * layers + [6])
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3)
    x = torch.randn(batch, 12)
    y = torch.randn(batch, 6)
    for _ in range(5):
        opt.zero_grad(set_to_none=True)
        torch.nn.functional.mse_loss(net(x), y).backward()
        opt.step()
    # Rounds of `steps // rounds` steps: the mean over all of them, and the best round
    # (the shared machine's load comes and goes).
    rounds = 3
    per = max(1, steps // rounds)
    dts = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(per):
            opt.zero_grad(set_to_none=True)
            torch.nn.functional.mse_loss(net(x), y).backward()
            opt.step()
        dts.append(time.perf_counter() - t0)
    return {"step": "train", "hidden": hidden, "layers": layers, "batch": batch,
            "samples_per_s": batch * per * rounds / sum(dts),
            "best_samples_per_s": batch * per / min(dts)}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("step", choices=["adapt", "train", "matmul"])
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--layers", type=int, default=3)
    p.add_argument("--n", type=int, default=3000)
    p.add_argument("--k", type=int, default=30)
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--reps", type=int, default=9)
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    if a.step == "adapt":
        r = bench_adapt(a.hidden, a.layers, a.n, a.k, a.reps)
    elif a.step == "matmul":
        r = bench_matmul(a.n, a.reps)
    else:
        r = bench_train(a.hidden, a.layers, a.batch, a.steps)
    r["torch"] = torch.__version__
    r["threads"] = torch.get_num_threads()
    print(json.dumps(r), flush=True)


if __name__ == "__main__":
    main()
