# Node parameters of the ROS 2 graph (the platform itself: config/platform.yaml). Both files go to every node:
# (the timeouts are wall seconds: in lockstep a stalled simulation is not a danger, so they are generous here;
#  a hardware graph in wall_clock mode wants them near a few servo cycles, e.g. 0.01-0.05 s)
#   ros2 run stewart_lm <exe> --ros-args --params-file config/platform.yaml --params-file config/graph.yaml
/**:
  ros__parameters:
    use_sim_time: true        # simulated time from platform_sim's /clock (false in wall_clock mode)
    mode: lockstep            # lockstep (simulated time) | wall_clock (timers, what hardware needs)
    observation_decimation: 4 # pose, pose reference / estimate, actuator states and motor values every n cycles (1 kHz)
    clock_decimation: 4       # lockstep: /clock every n cycles (1 kHz); the nodes take the cycle from the stamps
/**/platform_sim:
  ros__parameters:
    # real_time_factor (default 1.0; 0 = as fast as possible) and duration ([s] of simulated time, default 0 =
    # until stopped) are set per run: stewart-lm sim --real-time-factor X --duration S, or -p on ros2 run.
    start_delay: 0.5          # [s] wall time between discovering all peers and cycle 0 (late setpoints land)
    drive_timeout: 5.0        # [s] wall time a drive may stay silent before it counts as unpowered
    mechanism_substeps: 1     # RK4 steps per cycle
    marker_decimation: 100    # /platform/markers (MarkerArray for RViz / Foxglove) every n cycles (40 Hz)
    # recording gate (docs/ros_interface.md): never more than recorder_window cycles ahead of a recorder;
    # recorders (default 0; stewart-lm run sets 1) = how many must have reported before cycle 0
    recorder_window: 50       # [cycles] 20 .. 100 (the lockstep queues hold 200)
    recorder_timeout: 5.0     # [s] wall time a recorder may stay silent while the sim waits on it
/**/linear_motor:
  ros__parameters:
    command_timeout: 3.0      # [s] wall time without a command before the drive goes to HOLD
/**/controller:
  ros__parameters:
    feedback_timeout: 3.0     # [s] wall time without actuator states before commands stop
/**/inverse_kinematics:
  ros__parameters:
    fixed_frame: world
    max_setpoint_age: 1.0     # [s] older setpoints are stale
    max_setpoint_future: 0.1  # [s] setpoints stamped further ahead are rejected
    quaternion_tolerance: 0.001
    min_conditioning: 0.05    # reject setpoints closer to a singularity
    stream_gap: 0.05          # [s] setpoints closer than this form a stream whose velocity is followed
/**/forward_kinematics:
  ros__parameters:
    tolerance: 1.0e-12        # [m]
