"""Watching a mission live: a Foxglove WebSocket client on loopback during a lockstep mission receives pose, USBL
fix and mission-event messages that match the log's; a ground station on UDP gets the telemetry and its commands
are ignored and counted (or passed, when asked); the plan's markers are in the log and fit Foxglove's schemas; the
top view draws them."""

from __future__ import annotations

import glob
import json
import socket
import struct
import subprocess
import threading
import time

import pytest
from foxglove_check import check
from harness import MURK
from logread import read_all
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from websockets.sync.client import connect

MISSION = """
name: live
safety: {geofence: {radius: 60}, max_depth: 10, max_duration: 600}
tasks:
  - {kind: goto, n: 6, e: 2, depth: 2, tolerance: 1.5, timeout: 120}
  - {kind: hold, duration: 40}
  - {kind: survey, waypoints: [[6, 8], [0, 8]], depth: 2}
  - {kind: surface}
"""
WANTED = ("/nav/estimate", "/sensors/usbl", "/mission/events", "/mission/plan_scene", "/nav/estimate_fix")


class FoxgloveClient(threading.Thread):
    """A Foxglove WebSocket protocol client (subprotocol foxglove.sdk.v1, the SDK's name for it): subscribes to the
    WANTED topics as they are advertised and keeps (topic, log_time_ns, payload) of every message."""

    def __init__(self, url: str):
        super().__init__(daemon=True)
        self.url, self.got, self.error = url, [], None
        self.ready = threading.Event()

    def run(self):
        try:
            deadline = time.monotonic() + 30
            while True:
                try:
                    ws = connect(self.url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=5)
                    break
                except OSError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.05)
            self.ready.set()
            subs, by_channel, next_id = {}, {}, 1
            with ws:
                for frame in ws:
                    if isinstance(frame, str):
                        msg = json.loads(frame)
                        if msg.get("op") == "advertise":
                            for c in msg["channels"]:
                                if c["topic"] in WANTED:
                                    subs[next_id], by_channel[c["id"]] = c["topic"], next_id
                                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                        {"id": next_id, "channelId": c["id"]}]}))
                                    next_id += 1
                        elif msg.get("op") == "status" and msg.get("message", "").startswith("Unknown channel ID"):
                            # the SDK can advertise a channel a moment before it takes subscriptions to it (seen
                            # with foxglove-sdk 0.30.3 while channels are being created): ask again
                            cid = int(msg["message"].rsplit(":", 1)[1])
                            if cid in by_channel:
                                time.sleep(0.02)
                                ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                    {"id": by_channel[cid], "channelId": cid}]}))
                    elif frame[0] == 0x01:
                        sid, log_time = struct.unpack_from("<IQ", frame, 1)
                        self.got.append((subs[sid], log_time, bytes(frame[13:])))
        except Exception as exc:  # noqa: BLE001 - the server going away ends the stream; anything else is reported
            if not (self.got and "1000" in str(exc) or "1006" in str(exc) or "closed" in str(exc).lower()):
                self.error = exc


def test_a_websocket_client_sees_what_the_log_records(tmp_path):
    m = tmp_path / "live.yaml"
    m.write_text(MISSION)
    proc = subprocess.Popen([MURK, "run", str(m), "--lockstep", "--quiet", "--log-dir", str(tmp_path / "logs"),
                             "--foxglove", "127.0.0.1:0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    assert first.startswith("live view: ws://127.0.0.1:"), first + proc.stderr.read()
    url = first.split()[2]
    client = FoxgloveClient(url)
    client.start()
    out, err = proc.communicate(timeout=600)
    client.join(timeout=10)
    assert proc.returncode == 0, out + err
    assert client.error is None, client.error
    topics = read_all(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])
    seen = {t for t, _, _ in client.got}
    assert {"/nav/estimate", "/sensors/usbl", "/mission/events"} <= seen, seen
    logged = {(t, json.dumps(d, sort_keys=True)) for t in WANTED for _, d in topics.get(t, [])}
    for topic, _, payload in client.got:
        assert (topic, json.dumps(json.loads(payload), sort_keys=True)) in logged, topic
    events = [json.loads(p)["event"] for t, _, p in client.got if t == "/mission/events"]
    assert "finished" in events and len([t for t, _, _ in client.got if t == "/nav/estimate"]) > 20


def test_a_port_in_use_is_one_line(tmp_path):
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    m = tmp_path / "live.yaml"
    m.write_text(MISSION)
    proc = subprocess.run([MURK, "run", str(m), "--lockstep", "--foxglove", f"127.0.0.1:{busy.getsockname()[1]}"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "cannot serve Foxglove" in proc.stderr and "Traceback" not in proc.stderr
    bad = subprocess.run([MURK, "run", str(m), "--foxglove", "nonsense"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "[HOST:]PORT" in bad.stderr
    busy.close()


@pytest.mark.parametrize("commands", [False, True])
def test_a_ground_station_on_udp_watches_and_its_commands_are_counted(tmp_path, commands):
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.5)
    m = tmp_path / "live.yaml"
    m.write_text(MISSION)
    args = [MURK, "run", str(m), "--lockstep", "--quiet", "--log-dir", str(tmp_path / "logs"), "--gcs-udp",
            f"127.0.0.1:{gcs.getsockname()[1]}"] + (["--gcs-udp-commands"] if commands else [])
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parser = mavlink.MAVLink(None)
    qgc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    heard, sent, relay = [], 0, None
    while proc.poll() is None:
        try:
            data, relay = gcs.recvfrom(65536)
        except TimeoutError:
            continue
        heard += [x for x in parser.parse_buffer(data) or [] if x.get_type() != "BAD_DATA"]
        if relay and sent < 5:  # what QGroundControl would send: a parameter read
            gcs.sendto(mavlink.MAVLink_param_request_read_message(1, 1, b"SIM_BUOYANCY", -1).pack(qgc), relay)
            sent += 1
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, out + err
    kinds = {x.get_type() for x in heard}
    assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"} <= kinds and all(x.get_srcSystem() == 1 for x in heard)
    topics = read_all(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])
    stats = topics["/gcs_udp/stats"][-1][1]
    assert stats["forwarded"] > 100
    answered = any(x.get_type() == "PARAM_VALUE" and x.param_id == "SIM_BUOYANCY" for x in heard)
    if commands:
        assert stats["passed"] == sent and answered
    else:
        assert stats["ignored"] == sent == 5 and stats["passed"] == 0 and not answered


def test_the_plan_markers_are_logged_and_fit_foxglove_schemas(tmp_path):
    m = tmp_path / "live.yaml"
    m.write_text(MISSION)
    proc = subprocess.run([MURK, "run", str(m), "--lockstep", "--quiet", "--log-dir", str(tmp_path / "logs")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    log = glob.glob(str(tmp_path / "logs" / "*.mcap"))[0]
    topics = read_all(log)
    plan = topics["/mission/plan"][0][1]
    assert [t["kind"] for t in plan["tasks"]] == ["goto", "hold", "survey", "surface"]
    assert plan["tasks"][2]["markers"][0]["points"] == [[6.0, 8.0, 2.0], [0.0, 8.0, 2.0]]
    assert len(plan["geofence"]) > 60
    for topic, schema in (("/mission/plan_scene", "foxglove.SceneUpdate"), ("/mission/plan_geojson",
                          "foxglove.GeoJSON"), ("/nav/estimate_fix", "foxglove.LocationFix"),
                          ("/nav/truth_fix", "foxglove.LocationFix"), ("/sensors/usbl", "foxglove.LocationFix")):
        assert topics.get(topic), topic
        for _, d in topics[topic][:30]:
            check(schema, d)
    features = json.loads(topics["/mission/plan_geojson"][0][1]["geojson"])["features"]
    assert {f["geometry"]["type"] for f in features} == {"Polygon", "Point", "LineString"}
    depth = [d["estimate_m"] for _, d in topics["/nav/depth"]]
    assert max(depth) > 1.5  # positive down
    import matplotlib.pyplot as plt

    from autonomy.logs.plots import plot_all, top_view
    from autonomy.logs.read import open_log

    run = open_log(log)
    fig, ax = plt.subplots()
    drawn = top_view(run, ax)
    assert int(drawn["markers"]) == 3  # the fence, the goto target, the survey's legs
    assert any("2 hold" in t.get_text() or "3 survey" in t.get_text() for t in ax.texts)
    plt.close(fig)
    paths = plot_all(run, str(tmp_path / "plots"))
    assert {"top_view", "depth", "error"} <= set(paths)
