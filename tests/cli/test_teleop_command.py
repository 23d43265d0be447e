"""`dwellcam teleop --scenario hardware_firmware.yaml` as a process, stopped by a real SIGINT
(what Ctrl-C sends), against a loopback dVRK and a pty firmware peer."""

import contextlib
import signal
import socket
import subprocess
import sys
import time

import numpy as np
from pydrake.common.yaml import yaml_dump_typed

from dwellcam.analysis.hardware.sprk_firmware import HOME_FRAME
from dwellcam.analysis.testing.dvrk_socket_datagrams import make_bridge_datagram
from dwellcam.analysis.testing.sprk_firmware_peer import PtyFirmwarePeer
from dwellcam.diagrams.scenario import load_scenario
from tests.paths import SCENARIOS

SCENARIO = SCENARIOS / "hardware_firmware.yaml"
SAFETY_NET = 300.0
"""s a wait lasts before the test gives up (a loaded machine starts the child slowly)."""


def free_udp_port() -> int:
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_DGRAM)) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_for(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def told_the_end(peer) -> bool:
    """The firmware was sent x <= -0.17 in (22 mm of master -> -4.4 mm of platform)."""
    return any(
        f.frame != HOME_FRAME and f.command.translation_in[0] <= -0.17 + 1e-9
        for f in peer.snapshot()[0]
    )


def test_teleop_command_on_hardware_stops_on_sigint_and_homes(tmp_path):
    pose_port = free_udp_port()
    with PtyFirmwarePeer() as peer:
        scenario = load_scenario(SCENARIO)
        scenario.mtm.pose_address = f"127.0.0.1:{pose_port}"
        scenario.mtm.sender_hosts = ["127.0.0.1"]
        scenario.platform.port = peer.device_path
        # A loaded machine stalls this sender and the pty's reader (a thread here) for longer
        # than the shipped 50 ms watchdog and 50 ms write timeout; neither is tested here.
        scenario.mtm.watchdog_timeout = scenario.mtm.pedal_timeout = 1.0
        scenario.platform.write_timeout = 5.0
        scenario.camera = None
        path = tmp_path / "rig.yaml"
        path.write_text(yaml_dump_typed(scenario))
        child = subprocess.Popen(
            [sys.executable, "-m", "dwellcam", "teleop", "--scenario", str(path), "--no-meshcat"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # Running once the driver has homed the platform on opening the port.
            assert wait_for(lambda: peer.snapshot()[0], timeout=SAFETY_NET), "teleop never started"
            p0 = np.array([0.0, -0.36, 0.13])
            pose_to = ("127.0.0.1", pose_port)
            # 250 Hz: press at 40 ms, then 20 mm/s of master until the firmware has been told
            # -0.17 in (22 mm of master), then Ctrl-C (a loaded machine only delays it).
            end = time.monotonic() + SAFETY_NET
            k = 0
            while not told_the_end(peer) and time.monotonic() < end:
                t = 0.004 * k
                p = p0 + [0.02 * max(t - 0.1, 0.0), 0.0, 0.0]
                data = make_bridge_datagram(np.eye(3), p, seq=k, sent=50.0 + t, pedal=k >= 10)
                sender.sendto(data, pose_to)
                k += 1
                time.sleep(0.004)
            child.send_signal(signal.SIGINT)  # Ctrl-C
            output, _ = child.communicate(timeout=SAFETY_NET)
        finally:
            sender.close()
            if child.poll() is None:
                child.kill()
                child.communicate()
        assert wait_for(lambda: peer.snapshot()[0][-1].frame == HOME_FRAME, timeout=SAFETY_NET)
        frames, _, violations = peer.snapshot()
    assert child.returncode == 0, output
    assert "stopped by ctrl-c" in output
    assert violations == [] and frames[0].frame == HOME_FRAME
    poses = [f for f in frames if f.frame != HOME_FRAME]
    # 22 mm of master or more -> -4.4 mm of platform (-0.17 in) or more before the interrupt.
    assert -0.47 <= poses[-1].command.translation_in[0] <= -0.17 + 1e-9
    assert frames[-1].frame == HOME_FRAME and frames[-2].frame != HOME_FRAME
