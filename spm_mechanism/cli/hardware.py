"""``spm servo scan`` and ``spm sim up``: the hardware edge and its simulators.

Only typer and the standard library at top level; the SDK, numpy and the
simulators load inside the commands so ``spm --help`` stays fast.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from typing import Optional

import typer

from laminate.cli._common import fail, json_text
from laminate.cli.extras import require

_MAX_SEED = 2**32 - 1  # seeds numpy takes (as spm's other commands bound them)

servo_app = typer.Typer(help="Dynamixel servos (Protocol 2.0).", no_args_is_help=True, add_completion=False)
sim_app = typer.Typer(help="Simulated rig: virtual servo bus (pty) and NatNet mocap server.", no_args_is_help=True, add_completion=False)

_MODEL_NAMES = {1020: "XM430-W350", 1030: "XM430-W210", 1060: "XL430-W250", 1200: "XM540-W270"}



@servo_app.command("scan")
def scan_cmd(
    port: str = typer.Option(..., "--port", help="Serial port of the bus (e.g. /dev/ttyUSB0, or the pty of `spm sim up`)."),
    baudrate: int = typer.Option(1_000_000, "--baudrate", help="Bus speed, bit/s."),
    latency_ms: Optional[float] = typer.Option(None, "--latency-ms", min=0.0, max=255.0, help="USB adapter latency timer, ms (the FTDI range is 0-255; default: read from sysfs, else 16)."),
) -> None:
    """List the ids and models that answer a broadcast ping."""
    require("spm servo scan", "hardware")
    from spm_mechanism.hardware.servo import scan
    from spm_mechanism.hardware.servo_errors import ServoError
    from spm_mechanism.hardware.servo_link import read_latency_timer

    timer = read_latency_timer(port)
    if timer is not None and timer > 1:
        typer.echo(
            f"note: {port} has a {timer:g} ms USB latency timer; for fast cycles: "
            f"echo 1 | sudo tee /sys/bus/usb-serial/devices/{os.path.basename(os.path.realpath(port))}/latency_timer",
            err=True,
        )
    try:
        found = scan(port, baudrate=baudrate, latency_timer_ms=latency_ms)
    except ServoError as exc:
        raise fail(" ".join(str(exc).split()))
    if not found:
        typer.echo(f"no servo answered on {port} at {baudrate} bit/s", err=True)
        raise typer.Exit(1)
    typer.echo(f"{'id':>3}  {'model':>5}  {'name':<11}  firmware")
    for dxl_id, (model, fw) in found.items():
        typer.echo(f"{dxl_id:>3}  {model:>5}  {_MODEL_NAMES.get(model, '?'):<11}  {fw}")


@sim_app.command("up")
def up_cmd(
    seed: int = typer.Option(0, "--seed", min=0, max=_MAX_SEED, help="Which simulated mechanism (plant errors, marker frames, noise)."),
    mocap_rate: float = typer.Option(300.0, "--mocap-rate", min=1.0, max=2000.0, help="Mocap frames per second (Motive: 240-360)."),
    mocap_port: int = typer.Option(0, "--mocap-port", min=0, max=65535, help="UDP command port of the NatNet server (0: any free port)."),
    drop: float = typer.Option(0.0, "--drop", min=0.0, max=1.0, help="Probability of a dropped servo status packet."),
    corrupt: float = typer.Option(0.0, "--corrupt", min=0.0, max=1.0, help="Probability of a status packet with a bad CRC."),
    late: float = typer.Option(0.0, "--late", min=0.0, max=1.0, help="Probability of a late status packet."),
    overload_after: Optional[int] = typer.Option(None, "--overload-after", min=0, help="Servo 1 overloads after this many status packets."),
    fault_seed: int = typer.Option(0, "--fault-seed", min=0, max=_MAX_SEED, help="Seed of the bus faults."),
    mocap_drop: float = typer.Option(0.002, "--mocap-drop", min=0.0, max=1.0, help="Probability of a lost mocap datagram."),
    mocap_loss: float = typer.Option(0.001, "--mocap-loss", min=0.0, max=1.0, help="Per body and frame, probability that tracking is lost for 2-20 frames."),
    duration: Optional[float] = typer.Option(None, "--duration", min=0.0, max=1e7, help="Stop after this many seconds (default: until Ctrl-C)."),
    payload: float = typer.Option(0.0, "--payload", min=0.0, max=2.0, help="Payload on the plate, kg (sags it through the servos' and links' compliance)."),
    payload_offset: str = typer.Option("0,0,20", "--payload-offset", help="Payload centre of mass X,Y,Z in mm, plate frame."),
    disturbance: Optional[str] = typer.Option(None, "--disturbance", help="Torque on the plate: step:START_S,TX,TY,TZ or slow:PERIOD_S,TX,TY,TZ (N mm, chassis frame)."),
    realtime: bool = typer.Option(False, "--realtime", help="Run the simulators at a real-time priority (SCHED_FIFO; needs the privilege)."),
) -> None:
    """Start the virtual servo bus and the mocap simulator; print the port and NatNet address.

    Then use any other command with ``--port PORT --mocap HOST:PORT`` exactly as on
    the real rig.  Runs until Ctrl-C (or ``--duration``).
    """
    from spm_mechanism import sim

    try:
        faults = sim.Faults(drop=drop, corrupt=corrupt, late=late, overload_after=overload_after, seed=fault_seed)
    except ValueError as exc:
        raise fail(str(exc))
    from spm_mechanism.plants.plant import Plant, PlantErrors
    from spm_mechanism.sim.harness import plant_imperfections
    from spm_mechanism.sim.payload import Disturbance

    try:
        offset = tuple(float(v) for v in payload_offset.split(","))
        if len(offset) != 3 or not all(math.isfinite(v) and abs(v) <= 1000.0 for v in offset):
            raise ValueError
    except ValueError:
        raise fail(f"--payload-offset {payload_offset[:60]!r}: expected X,Y,Z in mm, each within +-1000")
    try:
        dist = None if disturbance is None else Disturbance.parse(disturbance)
    except ValueError as exc:
        raise fail(f"--disturbance: {exc}")

    if realtime:
        from spm_mechanism.cli.control import realtime_priority

        realtime_priority()
    plant = Plant(PlantErrors.typical(seed=seed), seed=seed)
    imperfections = plant_imperfections(plant, drop=mocap_drop, loss_rate=mocap_loss)
    try:
        handle = sim.start(plant=plant, seed=seed, faults=faults, mocap_rate=mocap_rate, mocap_port=mocap_port,
                           imperfections=imperfections, payload=payload, payload_offset=offset, disturbance=dist)  # fmt: skip
    except OSError as exc:
        raise fail(f"cannot start the simulators (mocap port {mocap_port}): {exc}")

    def _terminate(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    # This process only simulates: a short thread switch interval lets the bus
    # thread answer while the mocap thread is solving the plant (which holds the GIL).
    sys.setswitchinterval(0.0001)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        typer.echo(json_text({"port": handle.port, "mocap": handle.mocap_address, "mocap_rate_hz": mocap_rate, "seed": seed,
                               "payload_kg": payload, "payload_offset_mm": list(offset), "disturbance": disturbance}))
        sys.stdout.flush()
        typer.echo(f"servo bus: {handle.port}   mocap (NatNet): {handle.mocap_address}", err=True)
        typer.echo(f"try: spm servo scan --port {handle.port}", err=True)
        typer.echo(f"     spm collect --port {handle.port} --mocap {handle.mocap_address} --out data.csv", err=True)
        typer.echo("Ctrl-C stops the simulators.", err=True)
        end = None if duration is None else time.monotonic() + duration
        while end is None or time.monotonic() < end:
            time.sleep(0.2 if end is None else max(0.0, min(0.2, end - time.monotonic())))
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        handle.stop()


def register(app: typer.Typer) -> None:
    """Add ``servo`` and ``sim`` to the ``spm`` app."""
    app.add_typer(servo_app, name="servo")
    app.add_typer(sim_app, name="sim")
