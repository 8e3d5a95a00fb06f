#!/usr/bin/env python3
"""Which compilation units of the Python wheel's build `cargo test --workspace` did not build.

maturin builds `python/` alone; cargo unifies features over the packages it is asked to build,
so a dependency shared with the workspace can get another feature set there and be compiled a
second time in CI's Python step. This compares cargo's unit graphs of the two builds (package,
target, mode, features, profile without its name, and the same for every dependency, recursively)
and lists the wheel's units that the test build does not have. Expected: only pyo3, numpy, their
build scripts and helpers, and leap-python itself. Needs a nightly toolchain (`--unit-graph` is
unstable); CI does not run it. See docs/ci.md.
"""
import json
import subprocess
import sys


def graph(args):
    out = subprocess.run(
        ["cargo", "+nightly", *args, "--unit-graph", "-Z", "unstable-options"],
        check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out)["units"]


def keys(units):
    memo = {}

    def key(i):
        if i not in memo:
            x = units[i]
            prof = {k: v for k, v in x["profile"].items() if k != "name"}
            own = (x["pkg_id"], x["target"]["name"], x["mode"], tuple(x["features"]),
                   json.dumps(prof, sort_keys=True), x["platform"])
            memo[i] = (own, tuple(sorted(key(d["index"]) for d in x["dependencies"])))
        return memo[i]

    return [key(i) for i in range(len(units))]


def main():
    ws = graph(["test", "--workspace", "--no-run"])
    py = graph(["build", "-p", "leap-python"])
    built = set(keys(ws))
    missing = [u for u, k in zip(py, keys(py)) if k not in built]
    names = sorted({u["pkg_id"].split("#")[-1] + " " + u["mode"] for u in missing})
    print(f"{len(missing)} of the wheel's {len(py)} units are not built by the tests "
          f"({len(names)} package/mode pairs):")
    for m in names:
        print("  " + m)
    return 0


if __name__ == "__main__":
    sys.exit(main())
