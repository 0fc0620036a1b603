"""A peer with multicast scouting on cannot reach the services without the router. The
scouting happens in a network namespace of its own (only loopback), so that it never meets
another zenoh process of this machine."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from .stack import ROOT

pytestmark = pytest.mark.timeout(600)


def _unshare_works() -> bool:
    if shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "-rn", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _unshare_works(), reason="needs unshare -n (network namespaces)")
def test_scouting_peer_cannot_reach_the_services(tmp_path):
    out = subprocess.run(["unshare", "-rn", sys.executable, "-m", "tests.deploy.scout_probe",
                          str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=540)
    assert out.returncode == 0, out.stderr[-2000:]
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen["monitor_sees_daq"] and seen["monitor_samples"]  # the bench is up, via router
    assert seen["rogue_peers_found_each_other"]  # scouting works in the namespace
    assert seen["rogue_saw_bench"] == [] and seen["rogue_alive"] == []
    assert seen["rogue_status_replies"] == 0
    assert seen["rogue_links"] == 1  # only the other rogue peer
