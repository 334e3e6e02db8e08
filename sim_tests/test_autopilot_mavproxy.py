"""A real third-party GCS, MAVProxy, against ``fishaware sim-autopilot``."""

import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


@pytest.mark.skipif(not MAVPROXY.exists() and not shutil.which("mavproxy.py"), reason="no MAVProxy")
def test_mavproxy_sees_heartbeat_changes_mode_and_arms():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    fa = Path(sys.executable).parent / "fishaware"
    sim = subprocess.Popen(
        [str(fa), "sim-autopilot", "--url", f"udpin:127.0.0.1:{port}", "--duration-s", "15",
         "--status-period-s", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        time.sleep(1.0)
        mp = subprocess.Popen(
            [str(MAVPROXY), f"--master=udpout:127.0.0.1:{port}", "--no-state",
             "--default-modules=mode,arm"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        for line, wait_s in (("", 5.0), ("mode ALT_HOLD", 2.0), ("arm throttle", 2.0)):
            time.sleep(wait_s)
            mp.stdin.write(line + "\n")
            mp.stdin.flush()
        time.sleep(1.5)
        mp.stdin.write("exit\n")
        mp.stdin.flush()
        out, _ = mp.communicate(timeout=10)
    finally:
        sim.terminate()
        sim_out, _ = sim.communicate(timeout=10)
    print(out[-1500:])
    print(sim_out[-800:])
    assert "Detected vehicle 1:1" in out
    assert "DO_SET_MODE: ACCEPTED" in out and "COMPONENT_ARM_DISARM: ACCEPTED" in out
    assert "ARMED" in out
    assert "mode ALT_HOLD  armed True" in sim_out
