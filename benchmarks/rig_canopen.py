"""The rig over CANopen on the wall clock, flown from an outside node: a 5 mm heave at 1 Hz sent as PoseStamped
setpoints (50 ms ahead of their stamps) into the shipped config/rig_canopen.yaml graph as processes (the simulated
CAN rig on python-can udp_multicast, held to its bitrate) and composed (``stewart-lm sim --rig canopen --composed``:
the rig's nodes in one process, the simulated CAN rig in its own), at the bus cycles asked. Prints per flight: the
SYNC's mean rate and p99 period deviation and the bus load measured (the master's /diagnostics) beside the load the PDO
mapping puts on the bus (``canbus.bus_cycle``: SYNC and PDOs, no heartbeats), the controller's step rate, whether
the following error tripped (at any time: also when the setpoints end, mid-motion), the platform's amplitude and phase
against the setpoints (fitted over the steady part), its RMS off the fitted sine, and the slope of its pose stamps
against the wall. ``--results`` writes the table to benchmarks/results/.

    python benchmarks/rig_canopen.py [--rates 50 100 200 250] [--graphs processes composed] [--flights 2] [--results]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))  # the flights of the drill tests
import results  # noqa: E402
from rig_flights import OUTLIER, fly, tracking  # noqa: E402

from stewart_lm.canbus import bus_cycle  # noqa: E402

SECONDS = 10.0


def figures(flight) -> dict:
    master = flight.last("canopen_master")[2]
    controller = flight.last("controller")
    return {"sync": float(master.get("sync_rate_hz", "nan")),
            "p99": float(master.get("sync_p99_deviation_ms", "nan")),
            "load": float(master.get("bus_load", "nan")),
            "steps": float(controller[2].get("loop_rate_hz", "nan")),
            "tripped": flight.said("controller", "following error of actuator", level=2), **tracking(flight)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[50.0, 100.0, 200.0, 250.0],
                        help="bus cycles [Hz] (each a divisor of the 4 kHz servo rate)")
    parser.add_argument("--graphs", nargs="+", default=["processes", "composed"], choices=("processes", "composed"))
    parser.add_argument("--flights", type=int, default=2, help="flights per rate")
    parser.add_argument("--results", action="store_true", help="write benchmarks/results/rig_canopen.md")
    args = parser.parse_args()
    lines = ["| bus cycle | graph | flight | SYNC rate | p99 period deviation | bus load (PDOs and SYNC) "
             f"| controller steps | tripped | amplitude | phase | RMS off the sine | within {OUTLIER * 1e3:g} mm of it "
             "| pose stamps / wall |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for rate, kind, n in ((r, g, n) for r in args.rates for g in args.graphs for n in range(1, args.flights + 1)):
        nodes = ("can_rig", "canopen_master", "controller", "inverse_kinematics", "forward_kinematics")
        with tempfile.TemporaryDirectory() as tmp:
            f = figures(fly(Path(tmp), SECONDS, composed=kind == "composed", params={
                f"/**/{name}": {"ros__parameters": {"control": {"exchange_rate": rate}}} for name in nodes}))
        pdos = bus_cycle("csp", 6).load(rate, 1e6)
        line = (f"| {rate:g} Hz | {kind} | {n} | {f['sync']:.1f} Hz | {f['p99']:.1f} ms | {f['load']:.1%} ({pdos:.1%}) "
                f"| {f['steps']:.1f} Hz | {'yes' if f['tripped'] else 'no'} | {f['ratio']:.3f} | {f['phase']:+.1f} deg "
                f"| {f['rms'] * 1e6:.0f} um | {f['kept']:.0%} | {f['slope']:.5f} |")
        print(line, flush=True)
        lines.append(line)
    if args.results:
        print(f"written to {results.write('rig_canopen', lines)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
