"""The example rig of examples/external_plant, for the tests that run it."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

from sma_nodes.campaign.launcher import NodeProcess, parameter_arguments

from .harness import fresh_domain

__all__ = ["EXAMPLE", "example_module", "domain_env", "start_example_plant"]

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "external_plant" / "external_plant.py"


def example_module():
    """The example plant's module, imported from its file (it is no package of the project)."""
    spec = importlib.util.spec_from_file_location("external_plant", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def domain_env() -> dict:
    """This process's environment on a fresh private domain, discovery on this host only."""
    return {
        **os.environ,
        "ROS_DOMAIN_ID": str(fresh_domain()),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }


def start_example_plant(env: dict, log, **parameters) -> NodeProcess:
    """The example plant as its own process, with ``parameters`` (``-p key:=value``)."""
    command = [sys.executable, str(EXAMPLE), "--ros-args", *parameter_arguments(parameters)]
    popen = subprocess.Popen(
        command, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
    )
    return NodeProcess("external_plant", popen, log)
