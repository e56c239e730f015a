"""The Fast DDS profile of the graph (config/fastdds_profiles.xml, docs/lab-network.md): env.sh
sets it, Fast DDS loads it, and a service waits up to 2 s for its client to be discovered before
it gives a response up (100 ms without it)."""

from __future__ import annotations

import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROFILES = ROOT / "config" / "fastdds_profiles.xml"
PROBE = Path(__file__).with_name("service_probe.py")
NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_env_sh_points_fast_dds_at_the_profiles() -> None:
    out = subprocess.run(
        ["bash", "-c", "unset FASTRTPS_DEFAULT_PROFILES_FILE; source scripts/env.sh && "
         "echo \"$FASTRTPS_DEFAULT_PROFILES_FILE\""],
        cwd=ROOT, capture_output=True, text=True, timeout=60, check=True)
    assert Path(out.stdout.strip()) == PROFILES
    service = ET.parse(PROFILES).getroot().find(
        "f:profiles/f:data_writer[@profile_name='service']", NS)
    assert service is not None
    assert service.findtext("f:qos/f:reliability/f:max_blocking_time/f:sec", namespaces=NS) == "2"


def _response_wait(env: dict[str, str], profiles: Path) -> tuple[float, str]:
    """Seconds the probe server spent sending a response its client can never receive."""
    env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=str(profiles))
    server = subprocess.Popen([sys.executable, str(PROBE), "server"], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    client = subprocess.Popen([sys.executable, str(PROBE), "client"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out, _ = server.communicate(timeout=60)
    finally:
        client.kill()
        client.wait(10)
    match = re.search(r"send_s (-?[0-9.]+)", out)
    assert match is not None, out
    return float(match.group(1)), out


@pytest.mark.topic
def test_a_service_waits_two_seconds_for_its_client(ros_graph, tmp_path: Path) -> None:
    wait, out = _response_wait(ros_graph.env, PROFILES)
    assert "XMLPARSER" not in out, out  # the file loads without an error
    assert "client will not receive response" in out  # the probe's client is never matched
    assert 1.9 <= wait < 10.0, out
    # without the profile, rmw_fastrtps' default of 100 ms
    empty = tmp_path / "empty.xml"
    empty.write_text(f'<?xml version="1.0"?><dds xmlns="{NS["f"]}"><profiles/></dds>\n')
    wait, out = _response_wait(ros_graph.env, empty)
    assert 0.0 <= wait < 1.9, out
