"""The examples run end to end (shortened where they take arguments)."""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every example runs a real fit

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run(script, *args, cwd):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def test_identify_plant(tmp_path):
    out = run("identify_plant.py", cwd=tmp_path)
    assert "y(k) = 1.3050 y(k-1) - 0.6049 y(k-2) + 0.1628 u1(k-1) + 0.1374 u1(k-2)" in out


def test_sb3_identify(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = run("sb3_identify.py", "--steps", "400", "--algo", "PPO", "--out", "u.honu", cwd=tmp_path)
    assert "saved the identified unit" in out and (tmp_path / "u.honu").is_file()


def test_rl_on_model(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = run("rl_on_model.py", "--real-steps", "400", "--model-steps", "3072", cwd=tmp_path)
    assert "identified from 400 real steps" in out  # the phases are not silent
    assert "tested on the real environment" in out and "real return" in out
    assert (tmp_path / "rl_on_model.png").is_file()


def test_pendulum_free_run_over_the_top_from_noisy_angles(tmp_path):
    out = run("pendulum_free_run.py", "--noise", "0.01", cwd=tmp_path)
    nrmse = float(out.split("free-run NRMSE on the test:")[1].split()[0])
    assert "test angles up to 14.3 rad" in out and nrmse < 2e-3  # measured 1.5e-3
