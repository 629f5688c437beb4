"""The rig's CAN bus budget (stewart_lm/canbus.py): the frame length against a bit-level CAN 2.0A encoder written
here (the real CRC-15 and bit stuffing), the bus cycle of each drive mode against its PDO mapping, and the
simulated bus held to its bitrate."""

from __future__ import annotations

import re
from pathlib import Path

import can
import numpy as np
import pytest

from stewart_lm import canbus
from stewart_lm import cia402 as c
from stewart_lm.cli import main
from stewart_lm.params import config_dir


def crc15(bits: list[int]) -> list[int]:
    """CAN's CRC-15 (polynomial 0x4599) of a bit sequence, MSB first."""
    crc = 0
    for bit in bits:
        feedback = bit ^ (crc >> 14 & 1)
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= 0x4599
    return [crc >> (14 - i) & 1 for i in range(15)]


def wire_bits(identifier: int, data: bytes) -> int:
    """Bits of a CAN 2.0A data frame on the wire, interframe space included: SOF to CRC stuffed (a bit of the
    other level after five equal ones, stuff bits counted in the runs), then the CRC delimiter, ACK and EOF."""
    fields = [0] + [identifier >> (10 - i) & 1 for i in range(11)] + [0, 0, 0]  # SOF, ID, RTR, IDE, r0
    fields += [len(data) >> (3 - i) & 1 for i in range(4)]
    fields += [byte >> (7 - i) & 1 for byte in data for i in range(8)]
    fields += crc15(fields)
    stuffed, run, last = 0, 0, None
    for bit in fields:
        run = run + 1 if bit == last else 1
        last = bit
        if run == 5:
            stuffed += 1
            last, run = 1 - bit, 1  # the stuff bit starts a run of its own
    return len(fields) + stuffed + 1 + 2 + 7 + 3  # CRC delimiter, ACK slot and delimiter, EOF, interframe space


@pytest.mark.parametrize("size", range(9))
def test_no_frame_is_longer_than_the_worst_case_nor_shorter_than_unstuffed(size):
    rng = np.random.default_rng(size)
    frames = [(int(rng.integers(0, 2048)), bytes(rng.integers(0, 256, size, dtype=np.uint8))) for _ in range(2000)]
    frames += [(0, bytes(size)), (0x7FF, bytes([0xFF] * size)), (0x0F0, bytes([0x0F] * size))]  # long runs
    lengths = [wire_bits(ident, data) for ident, data in frames]
    assert min(lengths) >= canbus.frame_bits(size, worst_case=False) == 47 + 8 * size
    assert max(lengths) <= canbus.frame_bits(size)


def most_stuff_bits(n: int) -> int:
    """The most stuff bits any n-bit sequence gets (all 2^n of them, by dynamic programming over the run state:
    the level of the last bit on the wire and how many of it in a row)."""
    best = {(0, 1): 0, (1, 1): 0}  # after the first bit
    for _ in range(n - 1):
        after: dict = {}
        for (level, run), stuffed in best.items():
            for bit in (0, 1):
                state, extra = ((bit, run + 1), 0) if bit == level else ((bit, 1), 0)
                if state[1] == 5:  # five equal: a stuff bit of the other level starts a run of its own
                    state, extra = (1 - bit, 1), 1
                after[state] = max(after.get(state, -1), stuffed + extra)
        best = after
    return max(best.values())


def test_the_stuffing_bound_is_the_most_any_frame_can_get():
    """floor((g + 8 s - 1) / 4) is the most stuff bits of the g + 8 s stuffed bits of a frame, over every bit
    sequence (not only those a frame's CRC allows: an upper bound)."""
    for size in range(9):
        n = 34 + 8 * size
        assert canbus.frame_bits(size) - canbus.frame_bits(size, worst_case=False) == most_stuff_bits(n) == (n - 1) // 4


def test_the_worst_case_is_the_published_one():
    """Davis et al. 2007: a standard frame of 8 data bytes takes at most 135 bits, interframe space included."""
    assert [canbus.frame_bits(s) for s in (0, 1, 4, 8)] == [55, 65, 95, 135]


def test_a_frame_carries_at_most_eight_bytes():
    with pytest.raises(ValueError, match="0 to 8 data bytes, not 9"):
        canbus.frame_bits(9)


def test_each_mode_maps_what_its_drive_loops_take_in_pdos_of_at_most_eight_bytes():
    needs = {"csp": {c.TARGET_POSITION, c.VELOCITY_OFFSET, c.TORQUE_OFFSET, c.LOAD_MASS},
             "csv": {c.TARGET_VELOCITY, c.VELOCITY_OFFSET, c.TORQUE_OFFSET, c.LOAD_MASS}, "cst": {c.TARGET_TORQUE}}
    for mode, mapping in canbus.PDO_MAPPING.items():
        for pdo in (*mapping["rpdo"], *mapping["tpdo"]):
            assert sum(bits for _, bits in pdo) <= 64 and all(bits % 8 == 0 for _, bits in pdo)
        received = {obj for pdo in mapping["rpdo"] for obj, _ in pdo}
        assert received == needs[mode] | {c.CONTROLWORD}, mode
        assert {obj for pdo in mapping["tpdo"] for obj, _ in pdo} == {c.STATUSWORD, c.POSITION_ACTUAL,
                                                                       c.TORQUE_ACTUAL}


def test_a_bus_cycle_is_one_sync_and_every_drive_s_pdos():
    cycle = canbus.bus_cycle("csp", 6)  # per drive: RPDO 8 + 6 bytes, TPDO 8 bytes
    assert cycle.frames == 1 + 6 * 3
    assert cycle.bits == canbus.frame_bits(0) + 6 * (2 * canbus.frame_bits(8) + canbus.frame_bits(6))
    assert cycle.bits_unstuffed == 47 + 6 * (2 * 111 + 95)
    assert cycle.load(cycle.max_rate(1e6), 1e6) == pytest.approx(canbus.LOAD_LIMIT)
    two = canbus.bus_cycle("csp", 3)
    assert two.max_rate(1e6) > 1.9 * cycle.max_rate(1e6)  # two buses of three: about twice the rate
    with pytest.raises(ValueError, match="drive mode 'pp' has no PDO mapping; allowed: csp, csv, cst"):
        canbus.bus_cycle("pp", 6)
    with pytest.raises(ValueError, match="drives on a bus = 0"):
        canbus.bus_cycle("cst", 0)


def test_stewart_lm_bus_prints_the_budget_of_the_configured_mode(capsys, tmp_path):
    params = tmp_path / "csp.yaml"
    params.write_text("/**:\n  ros__parameters:\n    control:\n      drive_mode: csp\n      exchange_rate: 500.0\n")
    assert main(["bus", "--params-file", str(params)]) == 0
    out = capsys.readouterr().out
    cycle = canbus.bus_cycle("csp", 6)
    row = next(line for line in out.splitlines() if line.endswith("<- configured"))
    assert row.split()[:3] == ["csp", "6", "19"] and f"{cycle.load(500.0, 1e6):.0%}" in row
    assert main(["bus", "--bitrate", "-1"]) == 2
    assert "bitrate = -1.0; allowed: bit/s > 0" in capsys.readouterr().err


def damaged(tmp_path, eds: str, drop: tuple[str, ...], unmappable: str) -> str:
    """The shipped EDS without the sections ``drop`` and with object ``unmappable`` not PDO-mappable."""
    sections = [section for section in eds.split("\n[") if not section.startswith(drop)]
    sections = [section.replace("PDOMapping=1", "PDOMapping=0") if section.startswith(unmappable + "]") else section
                for section in sections]
    path = tmp_path / f"damaged_{len(list(tmp_path.iterdir()))}.eds"
    path.write_text("\n[".join(sections))
    return str(path)


def test_the_shipped_drive_carries_every_mode_and_a_damaged_one_says_what_it_lacks(tmp_path, capsys):
    shipped = config_dir() / "drives" / "linear_drive.eds"
    assert all(canbus.eds_problems(shipped, mode) == [] for mode in canbus.PDO_MAPPING)
    eds = damaged(tmp_path, shipped.read_text(), ("60B1]", "1401", "1601"), "6040")
    assert canbus.eds_problems(eds, "csp") == ["0x6040 Controlword is not PDO-mappable", "no RPDO 2 (0x1401 / "
                                               "0x1601)", "no object 0x60B1"]
    assert canbus.eds_problems(eds, "cst") == ["0x6040 Controlword is not PDO-mappable"]
    few = damaged(tmp_path, shipped.read_text(), ("1600sub2", "1600sub3", "1600sub4"), "6040")
    assert "RPDO 1 has fewer than 3 writable mapping entries (0x1600)" in canbus.eds_problems(few, "csp")
    assert main(["bus", "--eds", str(shipped)]) == 0
    assert main(["bus", "--eds", eds]) == 1  # the configured mode (cst) cannot be carried
    assert f"{eds}, cst: 0x6040 Controlword is not PDO-mappable" in capsys.readouterr().out


def test_the_bus_figures_of_the_interface_document_are_what_the_code_computes():
    """docs/ros_interface.md, "On a CAN bus": frames, bits and the fastest cycle at 70 % load, as printed."""
    text = " ".join((Path(__file__).resolve().parents[1] / "docs" / "ros_interface.md").read_text().split())
    found = re.search(r"csp/csv (\d+) frames, (\d+) bits \((\d+) Hz at 70 % load\), cst (\d+) frames, (\d+) bits "
                      r"\((\d+) Hz\); three drives on each of two buses: (\d+) Hz and (\d+) Hz", text)
    assert found, "the sentence on the bus budget is not there as this test reads it"
    csp, cst = canbus.bus_cycle("csp", 6), canbus.bus_cycle("cst", 6)
    assert [int(g) for g in found.groups()] == [
        csp.frames, csp.bits, round(csp.max_rate(1e6)), cst.frames, cst.bits, round(cst.max_rate(1e6)),
        round(canbus.bus_cycle("csp", 3).max_rate(1e6)), round(canbus.bus_cycle("cst", 3).max_rate(1e6))]


def test_bus_drills_are_read_and_a_bad_one_is_named_with_what_is_allowed():
    from stewart_lm.canbus import BusDrill, parse_bus_drills

    assert parse_bus_drills("silent:3@1.5, fault:6@0,cut@2") == [
        BusDrill("silent", 3, 1.5), BusDrill("fault", 6, 0.0), BusDrill("cut", 0, 2.0)]
    assert parse_bus_drills("") == []
    for bad in ("silent:7@1", "cut:2@1", "fault:2@-1", "jam:2@1", "silent:2@x"):
        with pytest.raises(ValueError, match="expected silent:J@T, fault:J@T \\(J 1-6\\) or cut@T") as refused:
            parse_bus_drills(f"silent:1@1,{bad}")
        assert repr(bad) in str(refused.value)


def test_a_simulated_bus_carries_no_more_than_its_bitrate():
    """100 frames of 8 bytes sent back to back on a virtual bus of 125 kbit/s: the other station receives them over
    at least 99 frame times (135 bits, 1.08 ms each) less the one burst the bus hands on early, and both count
    every bit; unpaced, the virtual bus delivers them in about a millisecond."""
    bitrate, n = 125_000, 100
    sender = canbus.BitrateBus(can.Bus(interface="virtual", channel="paced_test"), bitrate)
    receiver = canbus.BitrateBus(can.Bus(interface="virtual", channel="paced_test"), bitrate)
    try:
        for k in range(n):
            sender.send(can.Message(arbitration_id=0x181, data=[k] * 8, is_extended_id=False))
        got = [receiver.recv(1.0) for _ in range(n)]
    finally:
        sender.shutdown()
        receiver.shutdown()
    assert all(m is not None for m in got) and [m.data[0] for m in got] == list(range(n))
    frame = canbus.frame_bits(8) / bitrate
    assert got[-1].timestamp - got[0].timestamp >= (n - 1) * frame - canbus.BitrateBus.BURST
    assert sender.bits == receiver.bits == n * canbus.frame_bits(8)
