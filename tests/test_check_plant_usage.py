"""``sma-rig check-plant`` refuses bad usage in one line and exit 2, before it touches DDS."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    "args, reason",
    [
        (["--rig", "2rig"], "rig id '2rig' is not a one-level ROS namespace"),
        (["--timeout-s", "0"], "--timeout-s and --hold-s must be positive"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(args, reason):
    run = subprocess.run(
        [sys.executable, "-m", "sma_nodes.cli", "check-plant", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = run.stderr.splitlines()
    assert run.returncode == 2, run.stdout + run.stderr
    assert len(lines) == 1 and lines[0].startswith(f"sma-rig: error: {reason}"), run.stderr
    assert run.stdout == ""
