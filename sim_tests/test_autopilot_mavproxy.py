"""A real third-party GCS, MAVProxy, against ``fishaware sim-autopilot``."""

import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


class _Lines:
    """A process's output, read on a thread, waited on by content (no fixed sleeps)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.text = ""
        self._cv = threading.Condition()
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            with self._cv:
                self.text += line
                self._cv.notify_all()

    def wait(self, needle: str, timeout_s: float) -> float | None:
        t0 = time.monotonic()
        with self._cv:
            ok = self._cv.wait_for(lambda: needle in self.text, timeout_s)
        return time.monotonic() - t0 if ok else None


@pytest.mark.skipif(not MAVPROXY.exists() and not shutil.which("mavproxy.py"), reason="no MAVProxy")
def test_mavproxy_sees_heartbeat_changes_mode_and_arms():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    fa = Path(sys.executable).parent / "fishaware"
    sim = subprocess.Popen(
        [str(fa), "sim-autopilot", "--url", f"udpin:127.0.0.1:{port}", "--duration-s", "60",
         "--status-period-s", "0.5"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    mp = None
    try:
        sim_out = _Lines(sim)
        assert sim_out.wait("simulated ArduSub on", 30.0) is not None
        mp = subprocess.Popen(
            [str(MAVPROXY), f"--master=udpout:127.0.0.1:{port}", "--no-state",
             "--default-modules=mode,arm,param,fence"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        out = _Lines(mp)
        t_hb = out.wait("Detected vehicle 1:1", 30.0)
        # MAVProxy without a joystick sends no MANUAL_CONTROL: as on a real ArduSub, an armed
        # vehicle would disarm FS_PILOT_TIMEOUT after boot, so its operator turns that off
        assert out.wait("Received 15 parameters", 20.0) is not None, out.text[-1500:]
        mp.stdin.write("param set FS_PILOT_INPUT 0\n")
        mp.stdin.flush()
        for line, answer in (
            ("mode ALT_HOLD", "DO_SET_MODE: ACCEPTED"),
            ("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED"),
        ):
            mp.stdin.write(line + "\n")
            mp.stdin.flush()
            assert out.wait(answer, 10.0) is not None, out.text[-1500:]
        assert out.wait("ARMED", 5.0) is not None, out.text[-1500:] + sim_out.text[-1500:]
        t_sim = sim_out.wait("mode ALT_HOLD  armed True", 5.0)
        time.sleep(3.5)  # > FS_PILOT_TIMEOUT: still armed, no failsafe
        status = [ln for ln in sim_out.text.splitlines() if ln.startswith("t=")][-1]
        assert "armed True" in status and "failsafe" not in status, sim_out.text[-800:]
    finally:
        if mp is not None:
            mp.stdin.close()  # EOF: MAVProxy exits
            try:
                mp.wait(timeout=10)
            except subprocess.TimeoutExpired:
                mp.kill()
        sim.terminate()
        sim.wait(timeout=10)
    print(out.text[-1500:])
    print(sim_out.text[-800:])
    print(f"MAVProxy detected the vehicle {t_hb} s after starting")
    # MAVProxy's fence module reads a cleared SYS_STATUS GEOFENCE health bit as a breach
    assert "fence breach" not in out.text
    assert t_hb is not None and t_sim is not None
