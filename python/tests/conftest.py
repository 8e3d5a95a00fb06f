"""Fixtures of the `leap` Python tests: the CLI binary and a tiny trained model.

Every comparison in these tests is against the `leap` command-line tool, an
independent path through the same library (argument parsing, file readers and
writers), so the fixture trains with the CLI on a few seconds of simulated
data, once per session, in a temporary folder.

The binary is `$LEAP_BIN` if set, else the workspace's target/debug/leap or
target/release/leap (whichever is newer), else it is built with
`cargo build -p leap-cli`.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _find_leap() -> Path:
    env = os.environ.get("LEAP_BIN")
    if env:
        p = Path(env)
        if not p.is_file():
            raise RuntimeError(f"LEAP_BIN={env}: no such file")
        return p
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    found = [p for p in (target / "debug" / "leap", target / "release" / "leap") if p.is_file()]
    if not found:
        subprocess.run(["cargo", "build", "-p", "leap-cli"], cwd=REPO, check=True)
        found = [target / "debug" / "leap"]
    return max(found, key=lambda p: p.stat().st_mtime)


class Cli:
    """Runs `leap` in a folder; `ok` returns stdout, `fails` the error line."""

    def __init__(self, exe: Path, cwd: Path):
        self.exe = exe
        self.cwd = cwd

    def run(self, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run([str(self.exe), *args], cwd=self.cwd, capture_output=True, text=True)

    def ok(self, *args: str) -> str:
        r = self.run(*args)
        assert r.returncode == 0, f"leap {' '.join(args)} failed:\n{r.stderr}"
        return r.stdout

    def fails(self, *args: str) -> str:
        r = self.run(*args)
        assert r.returncode != 0, f"leap {' '.join(args)} succeeded:\n{r.stdout}"
        lines = [l for l in r.stderr.splitlines() if l.startswith("error: ")]
        assert lines, r.stderr
        return lines[-1][len("error: "):]


@pytest.fixture(scope="session")
def cli(tmp_path_factory) -> Cli:
    return Cli(_find_leap(), tmp_path_factory.mktemp("leap"))


@pytest.fixture(scope="session")
def trained(cli: Cli) -> Path:
    """Folder holding `model/` (trained by `leap train`), `window.csv`,
    `test.csv` (an unseen damage) and `w.json` (`leap adapt` on the window)."""
    d = cli.cwd
    (d / "train").mkdir()
    for damage, seed, out in [("", "1", "train/intact.csv"), ("VC A1", "2", "train/vca1.leapbin"), ("B C0", "3", "train/bc0.csv")]:
        cli.ok("sim", "record", "--damage", damage, "--specimen-seed", seed, "--seconds", "4", "--seed", seed, "--out", out)
    cli.ok("train", "--data", "train", "--out", "model", "--epochs", "2", "--hidden", "32",
           "--ensemble-k", "8", "--ensemble-samples", "200", "--seed", "5")
    cli.ok("sim", "record", "--damage", "VC C3", "--specimen-seed", "9", "--seconds", "30", "--seed", "11", "--out", "window.csv")
    cli.ok("sim", "record", "--damage", "VC C3", "--specimen-seed", "9", "--seconds", "3", "--seed", "12", "--out", "test.csv")
    # --force: this tiny model's training spread makes the guard refuse any window; the
    # bindings are under test here, not the guard (crates/leap-method/tests/trust.rs is).
    cli.ok("adapt", "--model", "model", "--window", "window.csv", "--out", "w.json", "--force")
    return d
