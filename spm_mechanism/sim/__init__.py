"""Simulators that speak the real wire protocols: Dynamixel bus (pty) and NatNet (UDP).

Interface (kept stable for identification and control)::

    from spm_mechanism import sim
    with sim.start(plant=None, seed=0, faults=None, mocap_rate=300.0) as rig:
        rig.port            # pty path: ServoPair(rig.port, ...) / PortHandler(rig.port)
        rig.mocap_address   # "127.0.0.1:PORT": NatNetClient(rig.mocap_address)
        rig.plant           # the simulated mechanism behind both
        rig.truth           # hidden constants (see spm_mechanism.sim.harness)
    sim.Faults(drop=0.0, corrupt=0.0, late=0.0, overload_after=None, seed=0, late_delay=0.05)
    rig.bus.faults = sim.Faults(...)      # change faults while running (re-seeds)
    rig.bus.stats                         # BusStats: packets, injected faults, goals seen
    rig.mocap.pause(s) / .lose_tracking(body_id, frames)   # mocap outages on demand
    sim.VirtualServoBus(ids, faults, wire_timing=False)    # the bus alone
    sim.NatNetServer(source, rate, imperfections)          # the mocap server alone

Modules: :mod:`~spm_mechanism.sim.servo_model` (XM430 control table and motion),
:mod:`~spm_mechanism.sim.bus` (the pty bus), :mod:`~spm_mechanism.sim.natnet`
(NatNet encoder and server), :mod:`~spm_mechanism.sim.harness` (the rig).

May import hardware (the wire formats it answers in), plants and kinematics.
"""

from spm_mechanism.sim.bus import BusStats, VirtualServoBus
from spm_mechanism.sim.faults import Faults
from spm_mechanism.sim.harness import SimHandle, start
from spm_mechanism.sim.natnet import BodyPose, MocapImperfections, NatNetServer
from spm_mechanism.sim.servo_model import XM430

__all__ = [
    "BodyPose",
    "BusStats",
    "Faults",
    "MocapImperfections",
    "NatNetServer",
    "SimHandle",
    "VirtualServoBus",
    "XM430",
    "start",
]
