"""Shared by the tests of the Python package: the CLI to compare with, small cases."""

import json
import os
import pathlib
import subprocess

import pytest

SOURCE_DIR = pathlib.Path(os.environ.get("USLC_SOURCE_DIR", pathlib.Path(__file__).parents[2]))

#: The delayed process of docs/PYTHON.md, with a short budget: a few seconds per tune.
DELAYED = "exp(-2*s)/(10*s+1)"
EXPERIMENT = {"duration": 40.0, "sample_time": 0.02}
CONTROLLER = {"kp": 1.0, "ki": 0.1, "kd": 0.5}
LEARNING = {"cycles": 15}

CASE_TOML = f"""
name = "delayed"
[plant]
transfer_function = "{DELAYED}"
[controller]
kp = 1.0
ki = 0.1
kd = 0.5
[experiment]
duration = 40.0
sample_time = 0.02
[learning]
cycles = 15
"""


def cli():
    path = os.environ.get("USLC_CLI")
    if not path:
        pytest.skip("USLC_CLI is not set (ctest sets it to the built uslc)")
    return path


def run_cli(*args, cwd=None):
    """The CLI's stdout parsed as JSON, or (exit code, stderr) when it fails (exit 3, a tune that
    ended without meeting its target, is no failure)."""
    done = subprocess.run([cli(), *args], capture_output=True, text=True, cwd=cwd, check=False)
    if done.returncode not in (0, 3):
        return done.returncode, done.stderr
    return json.loads(done.stdout)
