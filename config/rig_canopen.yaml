# The rig over CANopen (docs/ros_interface.md, "On a CAN bus"): the nodes a rig runs (inverse_kinematics,
# controller, forward_kinematics, and canopen_bus: the bus master with a CiA 402 driver per drive) on the wall
# clock, and on a simulated bus the simulated CAN rig (can_rig) in its own process. Given after
# config/platform.yaml and config/graph.yaml; stewart-lm sim --rig canopen does. By hand:
#   ros2 run stewart_lm canopen_bus --ros-args --params-file config/platform.yaml \
#     --params-file config/graph.yaml --params-file config/rig_canopen.yaml
# On a real bus: can.interface socketcan, can.channel can0, and no can_rig (the drives are real).
/**:
  ros__parameters:
    use_sim_time: false       # the rig runs on the wall clock
    mode: wall_clock
    control:
      drive_mode: csp         # the drives close position, speed and current (CiA 402 cyclic synchronous position)
      feedforward: static     # velocity and the static forces: a reference on the wall clock is sampled with
                              # jitter, and its inertial force (from its second difference) with it
      following_error_limit: 0.005  # [m] the trip: a bus cycle's latency at the manoeuvres' speeds (0.5 mm at 4 kHz)
      exchange_rate: 50.0     # [Hz] the bus cycle (the bus would carry 312 Hz: docs/ros_interface.md); 100 Hz on
                              # an idle machine (a 2 Hz pitch: 7 % too large at 50 Hz, 0.4 % at 100 Hz), but here,
                              # a core busy, 100 Hz is 1.2 % off a 1 Hz heave, composed it trips (docs/performance.md)
    motion:
      jerk: [500.0, 500.0, 500.0, 1000.0, 1000.0, 1000.0]  # [m/s^3, rad/s^3] an acceleration's change spread over
                              # 2 a / j = 40 ms, two bus cycles (platform.yaml's 2 ms: setpoints that end mid-motion
                              # stopped the reference within a cycle, and the re-timed commands tripped 1 flight in 5)
    can:
      interface: udp_multicast  # processes on one host; virtual: one process; socketcan: a Linux CAN adapter
      channel: 239.74.163.2     # the multicast group (socketcan: can0)
      bitrate: 1000000          # [bit/s]
      node_ids: [1, 2, 3, 4, 5, 6]  # drives 1-6
/**/canopen_master:
  ros__parameters:
    master_id: 127            # its heartbeat's node id
    master_heartbeat: 0.05    # [s]
    master_timeout: 0.5       # [s] the drives' watch on it (0x1016): they quick-stop when the master is silent
    heartbeat: 0.1            # [s] each drive's heartbeat (0x1017)
    heartbeat_timeout: 0.3    # [s] a drive silent this long is lost (three heartbeats; at 0.05 / 0.15 s a stall of
                              # the Python world or master here called all six lost before 1 composed flight in 5)
    boot_timeout: 30.0        # [s] configure waits this long for a drive's boot-up
    interpolation: linear     # csp between bus cycles (0x60C0): linear, or quadratic through the three newest
                              # (the core's: exact on a regular bus, a jerk from a command a cycle late)
    ride_through: 0.1         # [s] csp: a late command's path is followed this long past its sample, then held
    increments_per_metre: 1.0e9              # the drives' position unit (1 nm)
    home_offsets: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # [m] dV_j less each drive's position after its homing
/**/cia402_drive:
  ros__parameters:
    command_timeout: 0.5      # [s] without a command: HOLD (the drive's quick stop)
/**/controller:
  ros__parameters:
    feedback_timeout: 0.5     # [s] without a drive's state: commands stop, the drives quick-stop
/**/can_rig:
  ros__parameters:
    rpdo_timeout: 25          # [SYNCs] a drive enabled without RPDOs this long quick-stops (0x6007)
/**/bringup:
  ros__parameters:
    node_names: [actuator_1/cia402_drive, actuator_2/cia402_drive, actuator_3/cia402_drive,
                 actuator_4/cia402_drive, actuator_5/cia402_drive, actuator_6/cia402_drive, controller]
/**/manoeuvre:
  ros__parameters:
    rate: 100.0               # [Hz] setpoints (the path between them is the preview's curve)
    preview: 0.08             # [s] each sent this early: beyond the bus cycle and the smoother's lead, with room for
                              # the wall clock's jitter (at 0.02 s, one bus cycle, they came as a late stream)
