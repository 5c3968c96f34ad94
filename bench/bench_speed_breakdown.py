"""What the 8 s sweep's error at capture is made of (issue 25): the closed loop + dynamics with one source taken away at a time.

Fits the calibrated model and the dynamics as ``bench_speed.py`` does (unloaded, in-process
simulators), then tracks the Euler sweep with the closed loop + dynamics in each variant:

* ``as run``: the 50 g payload, the mocap's noise, the deadband push (``bench_speed.py``'s cell);
* ``no payload``: the payload off (what the adaptive term leaves of the model's error under it);
* ``no noise``: the simulated mocap without orientation or position noise (the plate's own error);
* ``no noise, no payload``: both;
* ``no deadband push``: the identified deadband set to 0 in the inverse;
* ``chassis per frame``: commands made relative to each frame's own chassis orientation, and the path anchored
  to one frame's (``chassis_tau`` 0, the paper's loop), not :class:`~spm_mechanism.control.rig_io.ChassisEstimate`'s;
* ``lookahead 1.2 ms``: the run's lookahead (``spm track --lookahead``) at the lag the plate keeps at capture;
* ``narrow differences``: the inverse's differences at 10 ms everywhere, never widened about the path's velocity
  steps and no run-up to a path that starts at speed (``DynamicClosedLoop(max_span=SPAN)``: before
  :func:`~spm_mechanism.control.feedforward.step_spans`).

``--bins N`` adds the error at capture over each of N equal parts of the path (where in the
path the error is: the steps at the start and where the sweep's parts meet).

Per run: pointing MAE against the latest frame and at capture; the error at capture split
into its part along the path's motion (a timing error: lag or lead) and across it (an
offset: sag, deadband, model) and that part as a lag (ms, least squares on the path's speed), its mean vector (a bias the run keeps), the MAE over
a 9-frame moving mean (what is left with most of the mocap's white noise averaged out), and
per part of the sweep (roll, pitch, both), per path speed and over the first 0.5 s.

    .venv/bin/python bench/bench_speed_breakdown.py --realtime --rate 300 --mocap-phase 0.6
    .venv/bin/python bench/bench_speed_breakdown.py --realtime --rate 300 --mocap-phase 0.6 --variants "as run,no noise"
    .venv/bin/python bench/bench_speed_breakdown.py --realtime --rate 300 --mocap-phase 0.6 --duration 2 --retime
    .venv/bin/python bench/bench_speed_breakdown.py --realtime --rate 300 --mocap-phase 0.6 --duration 4 \
        --variants "as run,narrow differences" --bins 24
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
from typing import Any

import numpy as np
from sim_runs import start_process, unloaded_data

from spm_mechanism import speed
from spm_mechanism.control import feedforward, track_record
from spm_mechanism.identification import dynamics, identify
from spm_mechanism.sim.natnet import MocapImperfections

VARIANTS = ("as run", "no payload", "no noise", "no noise, no payload", "no deadband push", "chassis per frame",
            "lookahead 1.2 ms", "narrow differences")


def breakdown(res: Any) -> dict[str, float]:
    """The error at capture of one run, split (deg): see the module docstring."""
    at = track_record._desired_at_capture(res)
    assert at is not None
    ok, nd = at
    na = res.actual[ok][:, :, 2]
    tf = res.frame_t[ok]
    # one row per frame (a frame is held over the cycles until the next comes)
    keep = np.concatenate([[True], np.diff(tf) > 1e-6])
    nd, na, tf = nd[keep], na[keep], tf[keep]
    err = np.degrees(np.arccos(np.clip(np.sum(nd * na, axis=1), -1.0, 1.0)))
    ev = np.degrees(na - nd)  # small-angle error vector of the normal
    vel = np.gradient(nd, tf, axis=0)
    speed_dps = np.degrees(np.linalg.norm(vel, axis=1))
    u = vel / np.maximum(np.linalg.norm(vel, axis=1, keepdims=True), 1e-9)
    along = np.sum(ev * u, axis=1)
    across = np.linalg.norm(ev - along[:, None] * u, axis=1)
    k = 9
    smooth = np.stack([np.convolve(ev[:, j], np.ones(k) / k, mode="same") for j in range(3)], axis=-1)[k:-k]
    dur = res.t[-1]
    part = np.minimum((tf / dur * 3).astype(int), 2)
    out = {
        "latest": float(res.stats()["pointing_mae_deg"]), "capture": float(err.mean()),
        "along": float(np.abs(along).mean()), "across": float(across.mean()),
        # the along-path error as a lag (positive: the plate behind its path), least squares on the path's speed
        "lag_ms": float(-1e3 * np.dot(along, speed_dps) / max(np.dot(speed_dps, speed_dps), 1e-12)),
        "bias": float(np.linalg.norm(ev.mean(axis=0))), "smoothed": float(np.linalg.norm(smooth, axis=1).mean()),
        "first_0.5s": float(err[tf < 0.5].mean()),
    }  # fmt: skip
    for i, name in enumerate(("roll", "pitch", "both")):
        out[name] = float(err[part == i].mean())
    for lo, hi in ((0, 20), (20, 60), (60, 1e9)):
        m = (speed_dps >= lo) & (speed_dps < hi)
        out[f"{lo}-{hi if hi < 1e9 else 'up'} deg/s"] = float(err[m].mean()) if m.any() else math.nan
    return out


def bins(res: Any, n: int, duration: float) -> list[float]:
    """The mean error at capture (deg) of the frames captured in each of ``n`` equal parts of the path (a run-up's
    frames, before the path's start, in the first)."""
    at = track_record._desired_at_capture(res)
    assert at is not None
    ok, nd = at
    err = track_record._angle_deg(nd, res.actual[ok][:, :, 2])  # pointing_synced_deg, with its frames' mask
    tf = res.frame_t[ok]
    part = np.clip((tf / duration * n).astype(int), 0, n - 1)
    return [float(err[part == i].mean()) if (part == i).any() else math.nan for i in range(n)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--rate", type=float, default=300.0, help="loop rate, Hz")
    ap.add_argument("--duration", type=float, default=8.0, help="the sweep's duration, s")
    ap.add_argument("--retime", action="store_true", help="the sweep retimed (spm track --retime; the speed table's last row)")
    ap.add_argument("--realtime", action="store_true", help="this process (loop and simulators) at SCHED_FIFO")
    ap.add_argument("--mocap-phase", type=float, default=None, metavar="MS")
    ap.add_argument("--position-p-gain", type=int, default=None, metavar="P")
    ap.add_argument("--bins", type=int, default=0, metavar="N", help="also the error at capture over N equal parts of the path")
    ap.add_argument("--variants", default=",".join(VARIANTS).replace(", no", " +no"),
                    help="comma-separated, of: " + "; ".join(VARIANTS) + " ('no noise +no payload' for both)")
    args = ap.parse_args()
    start_process(args.realtime, args.rate)
    data = unloaded_data(speed.full_speed_limits(), args.position_p_gain, excite=4.0)
    model = identify.fit_calibrated(data)
    dyn = dynamics.identify(data, model)
    sr = dyn.servo.to_json()
    print(f"dynamics: delay {sr['delay_ms']} ms, lag {[round(v, 1) for v in sr['time_constant_ms']]} ms, "
          f"deadband {[round(v, 3) for v in sr['deadband_deg']]} deg")  # fmt: skip
    phase = None if args.mocap_phase is None else args.mocap_phase / 1e3
    quiet = MocapImperfections(rotation_noise=0.0, position_noise=0.0)
    rows = []
    for name in (v.strip().replace(" +no", ", no") for v in args.variants.split(",")):
        if name not in VARIANTS:
            raise SystemExit(f"error: variant {name!r}: expected one of {', '.join(VARIANTS)}")
        kw: dict[str, Any] = {"rate": args.rate, "mocap_phase": phase, "position_p_gain": args.position_p_gain}
        d = dyn
        if "payload" in name:
            kw["payload"] = 0.0
        if "noise" in name:
            kw["imperfections"] = quiet
        if name == "lookahead 1.2 ms":
            kw["lookahead"] = 1.2e-3
        if name == "chassis per frame":
            kw["chassis_tau"] = 0.0
        if "deadband" in name:
            d = dataclasses.replace(dyn, servo=dataclasses.replace(dyn.servo, deadband=(0.0, 0.0)))
        if name == "narrow differences":
            kw["max_span"] = feedforward.SPAN
        rows.append((name, kw, d, [], []))
    for _ in range(args.repeats):  # the variants in turn, so a change in the machine's load falls on all of them
        for name, kw, d, got, binned in rows:
            res, dur, _ = speed.speed_track(model, d, "dynamics", args.duration, retime=args.retime, **kw)
            got.append(breakdown(res))
            if args.bins > 0:
                binned.append(bins(res, args.bins, dur))
            print(f"  {name:22s} " + "  ".join(f"{k} {v:.3f}" for k, v in got[-1].items())
                  + f"  load {os.getloadavg()[0]:.1f}", flush=True)  # fmt: skip
    print()
    print(f"{args.duration:g} s Euler sweep{' retimed' if args.retime else ''}, closed loop + dynamics, {args.rate:.0f} Hz"
          f"{'' if phase is None else f' phased {args.mocap_phase:g} ms'}; deg, median of {args.repeats}")  # fmt: skip
    keys = list(rows[0][3][0])
    print("| variant | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))
    for name, _, _, got, _ in rows:
        print(f"| {name} | " + " | ".join(f"{statistics.median(g[k] for g in got):.3f}" for k in keys) + " |")
    if args.bins > 0:
        dur = args.duration if not args.retime else None
        print()
        print(f"error at capture per {args.bins}th of the path (deg, median of {args.repeats}; from the part's start, s"
              f"{'' if dur is not None else ', of the retimed path'})")  # fmt: skip
        print("| from | " + " | ".join(name for name, *_ in rows) + " |")
        print("|---|" + "---|" * len(rows))
        for i in range(args.bins):
            frac = f"{i / args.bins:.3f}" if dur is None else f"{i * dur / args.bins:.2f}"
            print(f"| {frac} | " + " | ".join(f"{statistics.median(b[i] for b in r[4]):.3f}" for r in rows) + " |")


if __name__ == "__main__":
    main()
