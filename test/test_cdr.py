"""The CDR codec of the lockstep topics against rclpy's own serialization and two independent decoders."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from stewart_lm.ros import cdr  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402

NS = 123_456_789_012  # 123 s 456789012 ns
LAYOUTS = {  # every layout the graph uses, and two edge cases
    "carriages": (ifc.RAILS, (6, 6, 0)), "reference": (ifc.RAILS, (6, 6, 6)), "state": (["rail_3"], (1, 1, 1)),
    "force": (["rail_3"], (0, 0, 1)), "voltage": (["rail_3"], (0, 0, 2)), "motor": (ifc.MOTOR_FIELDS, (0, 0, 7)),
    "empty": ([], (0, 0, 0)), "odd name": (["a", "abcd", "abcdefgh"], (3, 0, 1)),
}
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def message(names, counts, values) -> JointState:
    n_p, n_v, _ = counts
    return ifc.joint_state(NS, names, values[:n_p], values[n_p:n_p + n_v], values[n_p + n_v:])


def same_but_padding(ours: bytes, theirs: bytes) -> None:
    """Byte for byte equal where we write data; where they differ ours is zero padding (Fast CDR leaves the
    alignment bytes unwritten, so rclpy's buffer shows whatever memory was there), and theirs may end with
    slack the serializer's size estimate left (never read)."""
    assert len(theirs) >= len(ours)
    differ = [i for i in range(len(ours)) if ours[i] != theirs[i]]
    assert all(ours[i] == 0 for i in differ), differ


@pytest.mark.parametrize("name", LAYOUTS)
def test_joint_state_bytes_are_rclpys(name):
    names, counts = LAYOUTS[name]
    layout = cdr.JointStateLayout(names, *counts)
    values = list(np.random.default_rng(len(name)).normal(size=sum(counts)))
    ours = layout.encode(NS, values)
    theirs = serialize_message(message(names, counts, values))
    same_but_padding(ours, theirs)
    # rclpy reads ours as the message; we read rclpy's, padding garbage and all
    back = deserialize_message(ours, JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (123, 456_789_012)
    assert list(back.name) == list(names)
    assert list(back.position) + list(back.velocity) + list(back.effort) == values
    assert layout.decode(theirs) == (NS, tuple(values))
    general = cdr.decode_joint_state(theirs)
    assert (general.ns, general.name, general.position + general.velocity + general.effort) == \
        (NS, tuple(names), tuple(values))
    # rosbags' own CDR deserializer (a second, independent implementation) reads ours
    msg = TYPESTORE.deserialize_cdr(ours, "sensor_msgs/msg/JointState")
    assert list(msg.name) == list(names) and msg.effort.tolist() == values[counts[0] + counts[1]:]


def test_a_recording_decoder_reads_our_bytes():
    """mcap-ros2-support (what Foxglove uses) decodes our JointState from the ros2msg schema."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    schema_text = TYPESTORE.generate_msgdef("sensor_msgs/msg/JointState", ros_version=2)[0].encode()
    decoder = DecoderFactory().decoder_for("cdr", Schema(id=1, name="sensor_msgs/msg/JointState", encoding="ros2msg",
                                                         data=schema_text))
    values = [0.1 * k for k in range(18)]
    msg = decoder(ifc.REFERENCE_CDR.encode(NS, values))
    assert list(msg.name) == list(ifc.RAILS)
    assert list(msg.position) + list(msg.velocity) + list(msg.effort) == values


def test_clock_and_pose_bytes_are_rclpys():
    ours = cdr.encode_clock(NS)
    same_but_padding(ours, serialize_message(Clock(clock=ifc.time_msg(NS))))
    assert cdr.decode_clock(serialize_message(Clock(clock=ifc.time_msg(NS)))) == NS
    pose = np.array([0.01, -0.02, 0.45, 0.1, -0.2, 0.3])
    ours = ifc.pose_bytes(pose, NS)
    theirs = serialize_message(ifc.pose_msg(pose, NS))
    same_but_padding(ours, theirs)
    back = deserialize_message(ours, PoseStamped)
    np.testing.assert_array_equal(ifc.pose_from_msg(back), ifc.pose_from_msg(ifc.pose_msg(pose, NS)))
    assert back.header.frame_id == ifc.FIXED_FRAME and cdr.header_stamp(ours) == NS


def test_another_layout_is_not_taken_for_this_one():
    """A JointState of other names or lengths decodes to None, and ``interface.read`` says what it is."""
    state = ifc.state_cdr(1)
    assert state.decode(ifc.state_cdr(2).encode(NS, (1.0, 2.0, 3.0))) is None  # rail_2, not rail_1
    two = serialize_message(ifc.joint_state(NS, ["rail_1"], [1.0, 2.0], [0.0], [0.0]))
    assert state.decode(two) is None
    why = ifc.read(state, two)
    assert "2 positions" in why and "need names ['rail_1'] with 1 positions" in why


@pytest.mark.parametrize("cut", [0, 3, 10, 30, 60])
def test_malformed_bytes_raise_a_clear_error(cut):
    data = serialize_message(ifc.joint_state(NS, ifc.RAILS, [0.0] * 6, [0.0] * 6))[:cut]
    with pytest.raises(cdr.CdrError):
        cdr.decode_joint_state(data)
    assert ifc.read(ifc.CARRIAGES_CDR, data).startswith("not a sensor_msgs/JointState")


def test_a_huge_sequence_count_is_refused_not_allocated():
    data = bytearray(serialize_message(ifc.joint_state(NS, ["rail_1"], [1.0])))
    data[20:24] = (2**31).to_bytes(4, "little")  # the names count
    with pytest.raises(cdr.CdrError, match="does not fit"):
        cdr.decode_joint_state(bytes(data))
