"""``stewart-lm sim``: the simulated platform on its own, to drive with PoseStamped setpoints (or fault drills)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub) -> None:
    sim = sub.add_parser("sim", help="start the simulated platform: ROS 2 nodes over DDS, simulated time",
                         description="Starts platform_sim, inverse_kinematics, controller, forward_kinematics and "
                                     "six linear_motor drives with the shipped parameters (config/platform.yaml, "
                                     "config/graph.yaml) on a private ROS_DOMAIN_ID with localhost-only "
                                     "discovery; stops them on Ctrl-C or SIGTERM.")
    sim.add_argument("--composed", action="store_true", help="all nodes in one process (faster)")
    sim.add_argument("--rig", choices=("sim", "canopen"), default="sim",
                     help="sim: the simulated platform in simulated time (default); canopen: the rig over CANopen on "
                          "the wall clock (config/rig_canopen.yaml): inverse_kinematics, controller, "
                          "forward_kinematics, the bus master and its six CiA 402 drivers, and the simulated CAN rig "
                          "behind the bus (with can.interface socketcan the real drives, no simulated rig)")
    sim.add_argument("--namespace", default="", help="the platform's ROS namespace, e.g. rig_a (default: the root)")
    sim.add_argument("--duration", type=float, default=0.0, help="simulated seconds to run; 0 = until stopped")
    sim.add_argument("--real-time-factor", type=float, default=1.0,
                     help="pace simulated time to X times wall time; 0 = as fast as possible (default 1)")
    sim.add_argument("--params-file", action="append", help="extra ROS parameter file (repeatable)")
    sim.add_argument("--log-dir", help="write each node's output to DIR/<node>.log")
    sim.add_argument("--fault", action="append", metavar="KIND:ACTUATOR@T",
                     help="a fault drill (repeatable): jam, power, encoder or overload[=N] of actuator 1-6 at T s of "
                          "simulated time, e.g. jam:3@0.5 (stewart_lm/faults.py); with --rig canopen a bus drill: "
                          "silent:J@T, fault:J@T (drive J) or cut@T (the master's bus), T wall seconds after all "
                          "six drives are enabled")
    sim.set_defaults(func=cmd_sim)


def cmd_sim(args: argparse.Namespace) -> int:
    from ..canbus import parse_bus_drills
    from ..faults import parse_faults
    from ..ros import graph
    from ..ros.runs import run

    overrides = {"real_time_factor": args.real_time_factor, "duration": args.duration}
    if args.fault:
        drills = (parse_bus_drills if args.rig == "canopen" else parse_faults)(",".join(args.fault))  # bad: exit 2
        overrides["faults"] = ",".join(args.fault)
        print("  fault drills: " + "; ".join(str(f) for f in drills))
    env = graph.use_ros_environment()
    ns = "/" + args.namespace.strip("/")
    if args.rig == "canopen":
        how = ("composed in one process, the simulated CAN rig in its own" if args.composed else
               f"as {len(graph.RIG_MODULES) + 1} processes (the simulated CAN rig and bringup too)")
        print(f"stewart-lm sim --rig canopen: the rig over CANopen on the wall clock {how}, in namespace {ns}, "
              f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (localhost only), duration {args.duration or 'until Ctrl-C'} "
              "s of wall time (config/rig_canopen.yaml: the bus, its cycle and the timeouts)")
    else:
        how = "composed in one process" if args.composed else f"as {graph.PLATFORM_NODES + 1} processes (bringup too)"
        print(f"stewart-lm sim: platform graph {how} in namespace {ns}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} "
              f"(localhost only), real-time factor {args.real_time_factor}, duration "
              f"{args.duration or 'until Ctrl-C'} s")
    print(f"  publish geometry_msgs/PoseStamped on {ns.rstrip('/')}/platform/pose_setpoint (frame 'world') to move it",
          flush=True)
    outcome = run(graph.param_files(args.params_file, args.rig), overrides, processes=not args.composed,
                  namespace=args.namespace, log_dir=Path(args.log_dir) if args.log_dir else None,
                  home_on_interrupt=False, rig=args.rig)
    print(f"  stopped: {outcome}")
    return 1 if outcome.failed else 0
