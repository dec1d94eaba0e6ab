"""Telemetry logs: both directions recorded, read by pymavlink's own tools, flushed within
a second of a SIGKILL, and a log cut off mid-record still readable."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from pymavlink import mavutil

from dcs_gcs.link.connection import connect, mavlink
from dcs_gcs.link.mission_client import MissionClient
from dcs_gcs.link.tlog import TlogWriter, packet_length, read_tlog
from dcs_gcs.mission.items import MissionItem

HERE = Path(__file__).parent


def _write_heartbeats(path, n, signed=False):
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    if signed:
        mav.signing.secret_key = bytes(32)
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 1
        mav.signing.timestamp = 1
    with TlogWriter(path) as log:
        for k in range(n):
            msg = mavlink.MAVLink_system_time_message(k, k)
            log.write(msg.pack(mav), timestamp=1_700_000_000 + k)
    return path


def test_pymavlink_reads_our_log(tmp_path):
    path = _write_heartbeats(tmp_path / "a.tlog", 50, signed=True)
    log = mavutil.mavlink_connection(str(path))
    stamps = []
    while (msg := log.recv_match(type="SYSTEM_TIME")) is not None:
        stamps.append((msg.time_boot_ms, msg._timestamp))
    assert [s[0] for s in stamps] == list(range(50))
    assert stamps[3][1] == 1_700_000_003  # our timestamps, to the microsecond
    ours = [(t, m.time_boot_ms) for t, m in read_tlog(path)]
    assert ours[-1] == (1_700_000_049, 49)


def test_a_stalled_disk_write_does_not_hold_up_senders(tmp_path):
    packet = mavlink.MAVLink_system_time_message(0, 0).pack(mavlink.MAVLink(None))
    log = TlogWriter(tmp_path / "stall.tlog", flush_interval=0.01)
    sent = threading.Event()
    with log._io_lock:  # the flusher is stuck in a file write (a disk stall)
        sender = threading.Thread(
            target=lambda: [log.write(packet) for _ in range(500)] and sent.set()
        )
        sender.start()
        assert sent.wait(5.0), "a sender waited on the disk"
    log.close()
    assert len(list(read_tlog(log.path))) == 500


def test_mavlogdump_reads_a_recorded_upload(tmp_path, scripted_peer):
    def vehicle(peer, msg):
        if msg.get_type() == "MISSION_COUNT":
            peer.mav.mission_request_int_send(255, 190, 0, 0)
        elif msg.get_type() == "MISSION_ITEM_INT":
            peer.mav.mission_ack_send(255, 190, 0, 0)

    peer = scripted_peer(vehicle)
    path = tmp_path / "flight.tlog"
    with connect(peer.url, tlog=path) as conn:
        MissionClient(conn).upload([MissionItem(0, 6, 16, x=1, y=2)], verify=False)
    out = subprocess.run(
        [sys.executable, "-m", "pymavlink.tools.mavlogdump", str(path)],  # a timestamped log
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    lines = out.splitlines()
    sent = {t for t in ("MISSION_COUNT", "MISSION_ITEM_INT") if any(t in ln for ln in lines)}
    got = {t for t in ("MISSION_REQUEST_INT", "MISSION_ACK") if any(t in ln for ln in lines)}
    assert sent == {"MISSION_COUNT", "MISSION_ITEM_INT"} and got == {
        "MISSION_REQUEST_INT",
        "MISSION_ACK",
    }
    sources = {m.get_srcSystem() for _, m in read_tlog(path) if m.get_type() == "HEARTBEAT"}
    assert sources == {1, 255}  # the vehicle's heartbeats and ours


def test_killed_writer_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "killed.tlog"
    env = {**os.environ, "PYTHONPATH": str(HERE.parents[1])}
    child = subprocess.Popen(
        [sys.executable, str(HERE / "tlog_writer_child.py"), str(path)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert child.stdout.readline().strip() == "started"
        time.sleep(1.7)
        killed_at = time.time()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=5)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=5)
    records = list(read_tlog(path))
    assert len(records) > 100
    assert killed_at - records[-1][0] < 1.0
    assert all(m.get_type() == "HEARTBEAT" for _, m in records)


def test_log_cut_mid_record_keeps_every_complete_record(tmp_path):
    path = _write_heartbeats(tmp_path / "cut.tlog", 20)
    data = path.read_bytes()
    ends = [0]
    while ends[-1] < len(data):
        ends.append(ends[-1] + 8 + packet_length(data, ends[-1] + 8))
    assert len(ends) == 21 and ends[-1] == len(data)
    last = ends[19]  # the 20th record starts here
    for cut in (last + 5, last + 8 + 3, ends[20] - 1):
        path.write_bytes(data[:cut])
        assert [m.time_boot_ms for _, m in read_tlog(path)] == list(range(19))
    path.write_bytes(data + b"\x00\x00\x00")
    assert len(list(read_tlog(path))) == 20
