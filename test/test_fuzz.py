"""Fuzzing what a user or the network can give (hypothesis): the setpoint checker of inverse_kinematics,
the manoeuvre loader, the parameter loader. Never an unhandled exception; never a reference outside the
workspace and the stroke."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stewart_lm.manoeuvre import ManoeuvreError, manoeuvre_fields, manoeuvre_from_dict, shipped_manoeuvres
from stewart_lm.params import ParameterError, config_dir, params_from_dict, ros_parameters

RAW = st.floats(allow_nan=True, allow_infinity=True)
ANY = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), RAW, st.text(max_size=12),
                st.lists(RAW, max_size=8), st.lists(st.text(max_size=4), max_size=3),
                st.dictionaries(st.text(max_size=4), st.integers(), max_size=2))
# the same examples every run (a failure is a finding to keep, not chance), no example database on disk
FUZZ = {"deadline": None, "derandomize": True, "database": None}
SHIPPED = {name: manoeuvre_fields(name)[0] for name in shipped_manoeuvres()}


@settings(max_examples=400, **FUZZ)
@given(name=st.sampled_from(sorted(SHIPPED)), key=st.sampled_from(
    ["kind", "amplitude", "frequency", "frequencies", "f_end", "duration", "fade", "offset", "phase", "centre",
     "name", "bogus"]), value=ANY, drop=st.booleans())
def test_the_manoeuvre_loader_takes_any_mutation_or_says_what_is_wrong(name, key, value, drop):
    data = copy.deepcopy(SHIPPED[name])
    if drop:
        data.pop(key, None)
    else:
        data[key] = value
    try:
        man = manoeuvre_from_dict(data, f"{name}.yaml")
    except ManoeuvreError as exc:
        assert f"{name}.yaml" in str(exc)  # names the file, and (tested elsewhere) the field and what is allowed
        return
    poses = man.poses(np.zeros(6), np.linspace(0.0, man.duration, 50))
    assert poses.shape == (50, 6) and np.all(np.isfinite(poses))


PLATFORM = ros_parameters(config_dir() / "platform.yaml")
KEYS = [(section, name) for section, values in PLATFORM.items() for name in values]


@settings(max_examples=400, **FUZZ)
@given(which=st.sampled_from(KEYS), value=ANY)
def test_the_parameter_loader_takes_any_value_or_says_what_is_wrong(which, value):
    section, name = which
    data = copy.deepcopy(PLATFORM)
    data[section][name] = value
    try:
        params = params_from_dict(data)
    except ParameterError as exc:
        assert f"{section}.{name}" in str(exc) or section in str(exc), str(exc)
        return
    assert params.validate() is params


rclpy = pytest.importorskip("rclpy")


@pytest.fixture(scope="module")
def ik_node():
    """The inverse_kinematics node itself (no graph): its checker and its reference generator."""
    from stewart_lm.ros import graph
    from stewart_lm.ros.inverse_kinematics import InverseKinematics

    rclpy.init(args=["fuzz", *graph.ros_args(graph.param_files(), {})])
    from rclpy.parameter import Parameter

    node = InverseKinematics(parameter_overrides=[Parameter("use_sim_time", value=False),
                                                  Parameter("mode", value="wall_clock")])  # stamps vs. the wall
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


FINITE = st.floats(-2.0, 2.0)
COORD = st.one_of(FINITE, RAW)


NEAR = st.tuples(*[st.floats(-0.15, 0.15)] * 3, *[st.floats(-0.4, 0.4)] * 3)  # about home: reach and beyond


@settings(max_examples=300, suppress_health_check=[HealthCheck.function_scoped_fixture], **FUZZ)
@given(position=st.tuples(COORD, COORD, COORD), quaternion=st.tuples(COORD, COORD, COORD, COORD),
       near=st.one_of(st.none(), NEAR), frame=st.sampled_from(["world", "world", "", "base_link", "wörld"]),
       age=st.one_of(st.just(None), st.floats(-5, 5)), ticks=st.integers(1, 40))
def test_any_setpoint_is_checked_and_the_reference_stays_in_the_envelope(ik_node, position, quaternion, near, frame,
                                                                          age, ticks):
    from geometry_msgs.msg import PoseStamped

    from stewart_lm import kinematics
    from stewart_lm.ros import interface as ifc

    node = ik_node
    msg = PoseStamped()
    msg.header.frame_id = frame
    now = node.get_clock().now().nanoseconds
    stamp = 0 if age is None else max(0, now - int(age * 1e9))
    msg.header.stamp = ifc.time_msg(stamp)
    p, o = msg.pose.position, msg.pose.orientation
    if near is not None:  # a plausible setpoint about home (many inside the workspace, some just outside)
        from stewart_lm.geometry import angles_to_quaternion

        position = tuple(node.plat.home[:3] + np.array(near[:3]))
        quaternion = tuple(angles_to_quaternion(*near[3:]))
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    reason = node.check(msg)
    assert reason is None or isinstance(reason, str)
    if reason is None:  # accepted: finite, unit quaternion, in the fixed frame, inside the workspace
        assert frame == "world" and all(math.isfinite(v) for v in (*position, *quaternion))
        assert not kinematics.workspace_violations(node.plat.geometry, ifc.pose_from_msg(msg), node.min_cond)
    node.on_setpoint(msg)  # accepted or refused, never raises
    lo, hi = node.plat.geometry.stroke
    for _ in range(ticks):
        node.tick(now)
        now += node.period_ns
        dV = node.model[0]
        assert np.all(np.isfinite(dV)) and np.all((dV >= lo - 1e-12) & (dV <= hi + 1e-12)), dV
