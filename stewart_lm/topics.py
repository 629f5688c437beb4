"""The names of the platform's ROS interface, in one place for the nodes and for the readers of recordings
(no ROS needed to import it). docs/ros_interface.md describes each topic: type, rate, QoS, content.

Names are relative: every node of a platform runs in the platform's namespace (``-r __ns:=/rig_a``, a launch
namespace, ``stewart-lm sim --namespace``) and a drive in ``<platform>/actuator_<j>``; in the root namespace they
resolve to /platform/pose_setpoint etc. /clock and /diagnostics stay absolute (rclpy's time source and the
diagnostic aggregator read them there); a namespaced lockstep platform remaps /clock into its namespace.
"""

from __future__ import annotations

FIXED_FRAME = "world"
BALANCE_FRAME = "balance"  # body axes of the model (x forward, y right, z down) at its moment reference
RAILS = tuple(f"rail_{j}" for j in range(1, 7))  # the joint names of the actuators' JointStates
MOTOR_FIELDS = ("i_d", "i_q", "u_d", "u_q", "i_q_peak", "u_peak", "winding_rise")  # a drive's motor values [A, A,
# V, V, A, V, K: the winding's rise over the ambient, thermal.py]

# topics
POSE_SETPOINT = "platform/pose_setpoint"  # PoseStamped: what the user asks for
POSE = "platform/pose"  # PoseStamped: the true pose (simulation) or the rig's pose sensor
TWIST = "platform/twist"  # TwistStamped: the true twist (the origin's velocity, the angular velocity; fixed frame)
POSE_REFERENCE = "platform/pose_reference"  # PoseStamped: the smoothed reference
POSE_ESTIMATE = "platform/pose_estimate"  # PoseStamped: from the encoders (forward kinematics)
PLATFORM_STATE = "platform/state"  # std_msgs/String, latched: one of PLATFORM_STATES
REFERENCE = "actuators/reference"  # JointState: position, velocity and force feed-forward per rail
ACTUATORS_STATE = "actuators/state"  # JointState: the six drive states of one cycle together
CARRIAGES = "sim/carriages"  # JointState: the simulated carriages' positions and velocities
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
MARKERS = "platform/markers"  # MarkerArray
RECORDER_PROGRESS = "sim/recorder_progress"  # std_msgs/Header: the recording gate
BALANCE = "balance/wrench"  # WrenchStamped: the balance, body axes at the moment reference
FREE_FLIGHT_STATE = "free_flight/state"  # JointState: the emulated aircraft's freed coordinate, rate, load

# services (std_srvs/Trigger)
PLATFORM_STOP = "platform/stop"  # served by inverse_kinematics: the controlled stop on request
PLATFORM_RESUME = "platform/resume"
PLATFORM_HOME = "platform/home"  # the controlled stop, then home at the motion limits
CONTROLLER_RESET = "controller/reset"  # clears a following-error trip or a feedback stop

# What inverse_kinematics says of the reference on PLATFORM_STATE (latched, on every change).
FOLLOWING = "following"  # tracking setpoints (or holding the last one)
STOPPING = "stopping"  # braking to rest after /platform/stop or /platform/home
STOPPED = "stopped"  # at rest after /platform/stop; setpoints refused until /platform/resume
HOMING = "homing"  # on its way home after /platform/home
AT_HOME = "at_home"  # at home after /platform/home, held; setpoints refused until /platform/resume
PLATFORM_STATES = (FOLLOWING, STOPPING, STOPPED, HOMING, AT_HOME)


def actuator_topic(j: int, leaf: str) -> str:
    """``actuator_<j>/<leaf>`` for state, command, motor, reset; j = 1..6 (the drive's own namespace)."""
    return f"actuator_{j}/{leaf}"


def force_topic(j: int) -> str:
    """Simulation-only coupling: the mean force drive j puts on the mechanism over a cycle."""
    return f"sim/actuator_{j}/force"


def join(namespace: str, name: str) -> str:
    """The absolute name of ``name`` in ``namespace`` (an absolute name stays as it is)."""
    return name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"


def matches(topic: str, name: str) -> bool:
    """Whether a recorded (resolved) topic is ``name`` under any namespace: /rig_a/platform/pose is POSE."""
    return topic == name or topic.endswith("/" + name.lstrip("/"))
