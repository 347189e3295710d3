"""A node asked for DDS security that it cannot have refuses to start: one line, exit 2, never unsecured.

On this stack (the PyPI Fast DDS wheels, built with ``HAVE_SECURITY 0``) no
node can be secured, so every executable must refuse, in rcl's default
``Permissive`` strategy too, where rcl itself would run the node unsecured.
"""

import os
import subprocess

import pytest

from sma_nodes.campaign.launcher import installed_executable

from .harness import fresh_domain

pytestmark = pytest.mark.slow

EXECUTABLES = ("plant_simulator", "sma_controller", "identifier", "bag_replay", "campaign")


@pytest.mark.parametrize("strategy", ["", "Permissive", "Enforce"])
@pytest.mark.parametrize("name", EXECUTABLES)
def test_security_requested_but_unavailable_refuses_to_start(tmp_path, name, strategy):
    env = {
        **os.environ,
        "ROS_DOMAIN_ID": str(fresh_domain()),
        "ROS_SECURITY_ENABLE": "true",
        "ROS_SECURITY_KEYSTORE": str(tmp_path / "no_keystore"),
    }
    env.pop("ROS_SECURITY_STRATEGY", None)
    if strategy:
        env["ROS_SECURITY_STRATEGY"] = strategy
    run = subprocess.run(
        [str(installed_executable(name)), "--ros-args", "-p", "bag:=bags/samples__design"],
        env=env,
        capture_output=True,
        text=True,
        timeout=30,
        stdin=subprocess.DEVNULL,
    )
    assert run.returncode == 2, (run.returncode, run.stdout, run.stderr)
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "security" in lines[0] and "never runs unsecured" in lines[0], (
        run.stderr
    )
    assert "Traceback" not in run.stdout + run.stderr
