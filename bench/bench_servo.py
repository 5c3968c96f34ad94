"""Servo I/O timing: one control cycle (sync-write two goals + sync-read two states).

Rows:

* over the virtual bus, its thread in this process (what ``sim.start`` gives);
* the same with the bytes' time on a 1 Mbit/s wire (78 bytes a cycle: 0.78 ms),
  closer to what real servos cost (add the USB adapter's latency on hardware);
* over the virtual bus in another process (``spm sim up``), like a real adapter;
* the stack alone, without I/O: ServoPair + dynamixel-sdk packet building and
  parsing against a PortHandler whose replies are canned (no pty, no emulator);
* decoding one NatNet frame.

Targets: a cycle over the virtual bus under 1 ms; the stack alone under 0.1 ms.
Run: ``.venv/bin/python bench/bench_servo.py`` (median of repeats, perf_counter).
Retries (a loaded machine can starve the simulator for tens of ms) are shown, not fatal.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time

import dynamixel_sdk as sdk
import numpy as np

from spm_mechanism.hardware import mocap
from spm_mechanism.hardware.servo import ServoLimits, ServoPair
from spm_mechanism.sim import BodyPose, VirtualServoBus
from spm_mechanism.sim.natnet import encode_frame

REPEATS = 7
CYCLES = 400
GOALS = ((0.2, -0.1), (-0.1, 0.2))


class CannedPort(sdk.PortHandler):
    """A PortHandler without I/O: replies come from a cache filled once by the emulator's handler."""

    def __init__(self, bus: VirtualServoBus) -> None:
        super().__init__("canned")
        self.bus = bus
        self.cache: dict[bytes, bytes] = {}
        self.rx = bytearray()
        self.tx_time_per_byte = 0.01

    def openPort(self) -> bool:  # noqa: N802
        self.is_open = True
        return True

    def setBaudRate(self, baudrate: int) -> bool:  # noqa: N802
        self.baudrate = baudrate
        return True

    def closePort(self) -> None:  # noqa: N802
        self.is_open = False

    def clearPort(self) -> None:  # noqa: N802
        self.rx.clear()

    def writePort(self, packet) -> int:  # noqa: N802
        key = bytes(packet)
        reply = self.cache.get(key)
        if reply is None:
            reply = b"".join(chunk for _, chunk in self.bus.handle(key))
            self.cache[key] = reply
        self.rx += reply
        return len(packet)

    def readPort(self, length: int) -> bytes:  # noqa: N802
        out = bytes(self.rx[:length])
        del self.rx[:length]
        return out

    def getBytesAvailable(self) -> int:  # noqa: N802
        return len(self.rx)


def time_cycles(sp: ServoPair, n: int) -> tuple[float, list[float]]:
    """Seconds per cycle over ``n`` cycles, and the single-cycle times."""
    singles = []
    t0 = time.perf_counter()
    for k in range(n):
        a = time.perf_counter()
        sp.write_positions(*GOALS[k % 2])
        sp.read_state()
        singles.append(time.perf_counter() - a)
    return (time.perf_counter() - t0) / n, singles


def bench_pair(sp: ServoPair) -> tuple[float, float, float, float, int]:
    """(median, p90, p99, mean) of single-cycle times (s) over REPEATS x CYCLES cycles, and retries."""
    sp.configure("position")
    sp.enable()
    time_cycles(sp, 50)  # warm-up
    singles: list[float] = []
    for _ in range(REPEATS):
        singles += time_cycles(sp, CYCLES)[1]
    p50, p90, p99 = (float(v) for v in np.percentile(singles, [50, 90, 99]))
    return p50, p90, p99, statistics.fmean(singles), sp.stats.retries


def main() -> None:
    limits = ServoLimits.from_workspace()
    rows = []
    with VirtualServoBus() as bus, ServoPair(bus.port, limits=limits, latency_timer_ms=16.0, max_retries=20) as sp:
        rows.append(("cycle, virtual bus thread in-process", *bench_pair(sp), 1.0))
    with VirtualServoBus(wire_timing=True) as bus, ServoPair(bus.port, limits=limits, latency_timer_ms=16.0, max_retries=20) as sp:
        rows.append(("cycle, same + 1 Mbit/s wire timing", *bench_pair(sp), None))
    up = subprocess.Popen(
        [sys.executable, "-c", "from spm_mechanism.cli import main; main()", "sim", "up", "--duration", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        port = json.loads(up.stdout.readline())["port"]
        with ServoPair(port, limits=limits, latency_timer_ms=16.0, max_retries=20) as sp:
            rows.append(("cycle, virtual bus in another process", *bench_pair(sp), 1.0))
    finally:
        up.terminate()
        up.wait(timeout=10)
    bus = VirtualServoBus()
    with ServoPair(CannedPort(bus), limits=limits) as sp:
        rows.append(("stack only (driver + SDK, no I/O)", *bench_pair(sp), 0.1))
    frame = encode_frame(1, [BodyPose(1, np.zeros(3), np.array([1.0, 0, 0, 0])), BodyPose(2, np.ones(3), np.array([1.0, 0, 0, 0]))], 1.0)
    singles = []
    for _ in range(REPEATS * CYCLES):
        t0 = time.perf_counter()
        mocap.decode_frame(mocap.split_message(frame)[1])
        singles.append(time.perf_counter() - t0)
    p50, p90, p99 = (float(v) for v in np.percentile(singles, [50, 90, 99]))
    rows.append(("decode one NatNet frame (2 bodies)", p50, p90, p99, statistics.fmean(singles), 0, None))

    print(f"{REPEATS * CYCLES} cycles per row; times in ms; target on the median")
    print(f"{'what':<40} {'median':>8} {'p90':>8} {'p99':>8} {'mean':>8} {'retries':>7} {'target':>8}")
    for name, p50, p90, p99, mean, retries, target in rows:
        tgt = "" if target is None else f"< {target:g}"
        flag = "" if target is None else ("  ok" if p50 * 1e3 < target else "  MISSED")
        print(f"{name:<40} {p50 * 1e3:>8.4f} {p90 * 1e3:>8.4f} {p99 * 1e3:>8.4f} {mean * 1e3:>8.4f} {retries:>7} {tgt:>8}{flag}")


if __name__ == "__main__":
    main()
