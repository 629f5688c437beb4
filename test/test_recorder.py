"""The recorder: one rosbag2 bag of split MCAP files that three independent readers open (rosbags' AnyReader on
the bag, the mcap library file by file with schema decoding, metadata.yaml against the files' own counts),
the run's parameters in the metadata, and what survives SIGINT, SIGTERM and SIGKILL (and `bag repair`)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.bag import custom_data, deserialize, read_messages, repair, storage_files  # noqa: E402
from stewart_lm.report import analyse  # noqa: E402
from stewart_lm.ros import graph  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402

TOPIC = ifc.join("/", ifc.CARRIAGES)  # as the bag names it (resolved); the topic of the recorder's progress
RATE = 400.0  # Hz
SPLIT = 0.5  # s
PRIMING = -1.0  # the value of the messages sent before the numbered stream, until the recorder reports them


def record(tmp_path, sig, seconds=3.0):
    """Recorder process; this test publishes a numbered JointState stream for ``seconds``, then ``sig``. The
    recorder matches this publisher in its own time (Fast DDS discovery: a publisher that sees the recorder's
    subscription may not be seen by it yet, and a volatile reader gets nothing from before; seen as the first
    65 messages missing under load), so PRIMING messages go first, until the recorder's progress report says it
    has written some (as platform_sim waits for it in a run). Returns (bag, numbered messages sent, log, the most
    messages the recorder was behind the stream, as its progress reports (every 10th message) told)."""
    out = tmp_path / "rec"
    env = graph.ros_environment()
    proc = subprocess.Popen([sys.executable, "-m", "stewart_lm.ros.recorder", "--ros-args", "-p", f"output:={out}",
                             "-p", f"split_seconds:={SPLIT}", "-p",
                             "manoeuvre:=pitch_oscillation", "-p", "profile:=all"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    node = rclpy.create_node("test_publisher")
    pub = node.create_publisher(JointState, TOPIC, ifc.LOCKSTEP_QOS)
    written = []  # the stamps of the recorder's progress reports
    node.create_subscription(Header, ifc.RECORDER_PROGRESS, lambda m: written.append(ifc.time_ns(m.stamp)),
                             ifc.PROGRESS_QOS)
    try:
        t0, k = time.monotonic(), 0
        while not any(written) and time.monotonic() - t0 < 60:  # a report of a primed message: stamp > 0
            k += 1
            pub.publish(ifc.joint_state(k, ["rail_1"], [PRIMING]))
            rclpy.spin_once(node, timeout_sec=1.0 / RATE)
        assert any(written), "the recorder did not come up, or never reported the priming messages"
        n, start, behind = 0, time.monotonic(), 0
        while time.monotonic() - start < seconds:
            pub.publish(ifc.joint_state((n + 1) * 1_000_000, ["rail_1"], [float(n)]))  # primed: stamps < 1 ms
            n += 1
            while (wait := start + n / RATE - time.monotonic()) > 0:
                rclpy.spin_once(node, timeout_sec=wait)
            newest = max(written) // 1_000_000 - 1  # the newest numbered message the recorder reports written
            behind = max(behind, n - 1 - newest)
        time.sleep(0.3)  # let the last messages arrive
        proc.send_signal(sig)
        log, _ = proc.communicate(timeout=30)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if proc.poll() is None:
            proc.kill()
    return out, n, log, behind


def numbered(values: np.ndarray) -> np.ndarray:
    """The numbered stream of a recording's values: after the PRIMING messages, which must all come first."""
    first = int(np.argmax(values != PRIMING)) if np.any(values != PRIMING) else len(values)
    assert np.all(values[first:] != PRIMING), "a priming message after the numbered stream began"
    return values[first:]


def numbers(out):
    return numbered(np.array([m.position[0] for t, _, m in read_messages(out, {TOPIC})]))


def mcap_numbers(out):
    """The same messages through the mcap library's own reader, file by file in the order metadata.yaml lists
    them, decoded by rclpy (no rosbags, no stewart_lm reader involved); checks each file's count against the
    metadata."""
    from rclpy.serialization import deserialize_message

    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == [f"{out.name}_{n}.mcap" for n in range(len(info["files"]))]
    values = []
    for entry in info["files"]:
        with open(out / entry["path"], "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            assert summary.statistics.message_count == entry["message_count"] > 0
            assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
            for _, channel, message in reader.iter_messages(topics=[TOPIC]):
                assert channel.message_encoding == "cdr"
                values.append(deserialize_message(message.data, JointState).position[0])
    return numbered(np.array(values))


def anyreader_numbers(out):
    """The same messages through rosbags' AnyReader on the bag directory (all files, in order)."""
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        qos = conns[0].ext.offered_qos_profiles
        # the publisher's, as discovery tells it and rosbag2 records it (history and depth are not on the wire)
        assert len(qos) == 1 and (qos[0].reliability.name, qos[0].durability.name) == ("RELIABLE", "TRANSIENT_LOCAL")
        return numbered(np.array([deserialize(raw, c.msgtype).position[0] for c, _, raw in reader.messages(conns)]))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_clean_stop_keeps_everything(tmp_path, sig):
    out, n, log, _ = record(tmp_path, sig)
    got = numbers(out)
    np.testing.assert_array_equal(got, np.arange(n))  # every message, in order, none twice
    np.testing.assert_array_equal(mcap_numbers(out), got)
    np.testing.assert_array_equal(anyreader_numbers(out), got)
    assert sorted(p.name for p in out.iterdir()) == sorted(["metadata.yaml", *(f.name for f in storage_files(out))])
    assert len(storage_files(out)) >= int(3.0 / SPLIT) - 1
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["version"], info["ros_distro"], info["storage_identifier"]) == (9, "jazzy", "mcap")
    (topic,) = [t for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] == TOPIC]
    primed = len([m for t, _, m in read_messages(out, {TOPIC}) if m.position[0] == PRIMING])
    assert primed > 0 and topic["message_count"] == primed + n
    assert info["message_count"] == sum(f["message_count"] for f in info["files"]) == \
        sum(t["message_count"] for t in info["topics_with_message_count"])
    assert topic["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    meta = custom_data(out)
    params = yaml.safe_load(meta["parameters"])["/**"]["ros__parameters"]
    assert params["motor.K_F"] == 145.5 and params["control.servo_rate"] == 4000.0
    assert yaml.safe_load(meta["manoeuvre"])["name"] == "pitch_oscillation"


def test_sigkill_loses_at_most_the_file_in_progress_and_repair_salvages_it(tmp_path):
    out, n, log, behind = record(tmp_path, signal.SIGKILL)
    listed = mcap_numbers(out)  # the closed files, as metadata.yaml lists them
    assert len(listed) > 0
    np.testing.assert_array_equal(listed, np.arange(len(listed)))  # a gap-free prefix
    # lost: the file in progress (SPLIT s of wall time, closed on a 0.125 s timer: 0.5 s of slack for a late
    # timer) and what the recorder had not written yet, at most the backlog its reports showed (~10-40 messages
    # here idle, 1.0 s and more with the suite and another process loading the cores)
    print(f"SIGKILL: {n - len(listed)} of {n} messages not in a closed file; the recorder at most {behind} behind")
    assert n - len(listed) <= (SPLIT + 0.5) * RATE + behind, (n, len(listed), behind)
    np.testing.assert_array_equal(anyreader_numbers(out), listed)
    got = numbers(out)  # the analysis reads the cut file too, up to the cut
    np.testing.assert_array_equal(got, np.arange(len(got)))
    assert len(got) >= len(listed)
    report = repair(out)  # a file cut before its first chunk reached the disk is removed, not listed empty
    assert len(report.salvaged) <= 1 and report.files == [f.name for f in storage_files(out)]
    repaired = mcap_numbers(out)  # every file is now listed, with its true count, and complete
    np.testing.assert_array_equal(repaired, got)
    np.testing.assert_array_equal(anyreader_numbers(out), got)


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["all", "analysis"])
def test_a_graph_run_records_its_profile_with_the_expected_counts_and_stamps(tmp_path, profile):
    """Composed graph + manoeuvre + recorder: read back with the mcap library, every topic of the profile is
    there and no other; with ``all`` each lockstep topic once per cycle on the cycle grid; the observation-rate
    topics every fourth cycle in both."""
    from rclpy.parameter import Parameter

    from stewart_lm.ros.executor import spin
    from stewart_lm.ros.manoeuvre import ManoeuvrePlayer
    from stewart_lm.ros.recorder import Recorder as BagRecorder
    from stewart_lm.ros.recorder import msgtype_name, stewart_topics

    man = tmp_path / "m.yaml"
    man.write_text("/**:\n  ros__parameters:\n    manoeuvre:\n      kind: sine\n"
                   "      amplitude: [0, 0, 0.002, 0, 0, 0]\n      frequency: 5.0\n"
                   "      duration: 0.2\n      fade: 0.05\n")
    files = graph.param_files()
    rclpy.init(args=["test", *graph.ros_args(files, {})])
    platform = graph.composed_nodes(files, {"real_time_factor": 0.0},
                                    {"platform_sim": {"duration": 0.25, "start_delay": 1.0, "recorders": 1}})
    nodes = platform.nodes
    out = tmp_path / "bag"
    recorder = BagRecorder(parameter_overrides=[Parameter("output", value=str(out)),
                                                Parameter("manoeuvre", value=str(man)),
                                                Parameter("profile", value=profile)])
    player = ManoeuvrePlayer(parameter_overrides=[Parameter("manoeuvre", value=str(man))])
    t0 = time.monotonic()
    try:
        spin([*nodes, player, recorder], until=lambda: platform.sim.finished or time.monotonic() - t0 > 120,
             linger=2.0)
    finally:
        for node in [*nodes, player, recorder]:
            node.destroy_node()
        rclpy.try_shutdown()
    relative = {ifc.join("/", t): t for t in stewart_topics(profile)}  # the bag has the resolved names
    stamps: dict[str, list[int]] = {}
    decoded: dict[str, list] = {}
    for path in storage_files(out):
        with open(path, "rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages():
                stamps.setdefault(relative[channel.topic], []).append(message.log_time)
        # as Foxglove and rosbag2 read it: each message decoded from the ros2msg schema in the file itself
        with open(path, "rb") as stream:
            for schema, channel, _, msg in make_reader(stream, decoder_factories=[DecoderFactory()]
                                                       ).iter_decoded_messages():
                assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr"), channel.topic
                assert schema.name == msgtype_name(stewart_topics(profile)[relative[channel.topic]])
                decoded.setdefault(relative[channel.topic], []).append(msg)
    assert {t: len(v) for t, v in decoded.items()} == {t: len(v) for t, v in stamps.items()}
    expected = set(stewart_topics(profile)) - {ifc.BALANCE, ifc.FREE_FLIGHT_STATE}  # no wind-tunnel model here: no
    # balance, and no free flight
    assert set(stamps) == expected, expected ^ set(stamps)
    cycles = 1001  # 0.25 s at 4 kHz, cycles 0..1000
    observed = (cycles + 3) // 4  # clock_decimation = observation_decimation = 4
    for topic in (ifc.CLOCK, ifc.ACTUATORS_STATE, ifc.POSE, ifc.POSE_REFERENCE, ifc.POSE_ESTIMATE,
                  *(ifc.actuator_topic(j, "motor") for j in range(1, 7))):
        assert len(stamps[topic]) == observed, (topic, len(stamps[topic]))
    # the bag's timestamps are simulated time: the clock messages are one per 4 cycles of 250 us
    clock = np.array(sorted(stamps[ifc.CLOCK]))
    np.testing.assert_array_equal(np.diff(clock), 1_000_000)
    assert clock[-1] - clock[0] == pytest.approx(0.25e9, abs=250_000)
    meta = custom_data(out)
    assert "parameters" in meta and "manoeuvre" in meta
    metrics = analyse(out)[0]  # what `stewart-lm analyze` reports of it
    c = metrics["completeness"]
    assert sorted(metrics["actuators"]) == [f"actuator_{j}" for j in range(1, 7)]
    for j in range(1, 7):  # the drives' windings on /actuator_j/motor, heating while they hold the platform
        rise = metrics["actuators"][f"actuator_{j}"]["winding_rise_K"]
        assert 0.0 <= rise["start"] < rise["end"] <= rise["peak"] < 1.0, rise
    if profile == "analysis":  # the cycles seen on /clock: every fourth
        assert (c["cycles_recorded"], c["cycles_missing"], c["cycle_s"]) == (observed, 0, 1e-3)
        return
    # the schema-decoded values are those rclpy published: carriage positions within the stroke, cycle stamps
    carriages = decoded[ifc.CARRIAGES]
    assert [list(m.name) for m in carriages[:1]] == [list(ifc.RAILS)]
    lo, hi = Platform.default().geometry.stroke
    assert all(lo <= v <= hi for m in carriages for v in m.position)
    assert sorted(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in carriages) == \
        [k * 250_000 for k in range(len(carriages))]
    per_cycle = [ifc.CARRIAGES] + [ifc.actuator_topic(j, "state") for j in range(1, 7)]
    for topic in per_cycle:
        assert len(stamps[topic]) == cycles, (topic, len(stamps[topic]))
    assert len(stamps[ifc.REFERENCE]) == 4 * observed  # each /clock brings the references up to the next
    for j in range(1, 7):
        assert len(stamps[ifc.force_topic(j)]) == cycles
        assert len(stamps[ifc.actuator_topic(j, "command")]) == cycles + 1  # commands run one cycle ahead
    assert (c["cycles_recorded"], c["cycles_missing"], c["cycle_s"]) == (cycles, 0, 250e-6)
