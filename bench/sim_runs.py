"""What the control benches share: the loop's process set up as ``spm track`` sets it, and the
unloaded data set (6 paths x 5 s through the in-process simulators) a model is fitted on."""

from __future__ import annotations

import math
import os
import sys
from typing import Any

from spm_mechanism import sim
from spm_mechanism.control import collect
from spm_mechanism.hardware.mocap import NatNetClient
from spm_mechanism.hardware.servo import ServoPair
from spm_mechanism.report import machine_description


def start_process(realtime: bool, rate: float) -> None:
    """SCHED_FIFO where asked (as a rig's controller runs), a GIL switch interval short beside the
    loop's period (as ``spm track`` sets it: the mocap client's thread must not wait a whole 5 ms
    slice), and the machine printed."""
    if realtime:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    sys.setswitchinterval(min(sys.getswitchinterval(), 0.2 / rate))
    print(f"machine: {machine_description()}")


def unloaded_data(limits: Any = None, position_p_gain: int | None = None, excite: float = 0.0) -> Any:
    """6 random paths x 5 s within +-45 deg at 60 deg/s on the unloaded simulated rig (seed 0), and an
    ``excite`` s excitation run after them (as ``spm collect --sim --excite``) where asked."""
    lim = [(-math.radians(45), math.radians(45))] * 2
    with sim.start(seed=0) as h, ServoPair(h.port, limits=limits, position_p_gain=position_p_gain) as servos, \
            NatNetClient(h.mocap_address) as mc:  # fmt: skip
        profiles = collect.make_profiles(6, 5.0, lim, seed=0, max_velocity=math.radians(60))
        data = collect.collect(servos, mc, profiles, 5.0, max_velocity=math.radians(60))
        if excite > 0.0:
            data.meta["excitation"] = collect.excite(servos, excite, lim)
    return data
