"""Watching a mission live: a Foxglove WebSocket client on loopback during a lockstep mission receives pose, USBL
fix and mission-event messages that match the log's; a ground station on UDP gets the telemetry and its commands
are ignored and counted (or passed, when asked); the plan's markers are in the log and fit Foxglove's schemas; the
top view draws them; a client that joins late still gets the plan and the other latest values, and the pose at the
filter's measurement rate."""

from __future__ import annotations

import fnmatch
import glob
import json
import os
import socket
import struct
import subprocess
import threading
import time

import pytest
from foxglove_check import check
from harness import MURK, ROOT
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

    def __init__(self, url: str, wanted=WANTED):
        super().__init__(daemon=True)
        self.url, self.got, self.error, self.wanted = url, [], None, wanted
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
                                if any(fnmatch.fnmatchcase(c["topic"], w) for w in self.wanted):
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


def _serve_live(tmp_path) -> tuple[subprocess.Popen, str]:
    """`murk run` of MISSION in lockstep with the live view on a free port: the process and the view's URL."""
    m = tmp_path / "live.yaml"
    m.write_text(MISSION)
    proc = subprocess.Popen([MURK, "run", str(m), "--lockstep", "--quiet", "--log-dir", str(tmp_path / "logs"),
                             "--foxglove", "127.0.0.1:0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    assert first.startswith("live view: ws://127.0.0.1:"), first + proc.stderr.read()
    return proc, first.split()[2]


def test_a_websocket_client_sees_what_the_log_records(tmp_path):
    proc, url = _serve_live(tmp_path)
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


LATE_WANTED = ("/mission/plan", "/mission/plan_scene", "/mission/plan_geojson", "/nav/pose", "/tf",
               "/mavlink/1/1/GPS_GLOBAL_ORIGIN", "/mavlink/1/1/HOME_POSITION", "/mavlink/1/1/PARAM_VALUE")


class Joined(FoxgloveClient):
    """Watches /mission/events and sets `started` once the mission's second task has started."""

    def __init__(self, url: str):
        super().__init__(url, ("/mission/events",))
        self.started = threading.Event()

    def run(self):
        watcher = threading.Thread(target=super().run, daemon=True)
        watcher.start()
        while watcher.is_alive() and not self.started.is_set():
            if any(e["event"] == "task_start" and e["detail"]["index"] == 1
                   for e in (json.loads(p) for _, _, p in list(self.got))):
                self.started.set()
            time.sleep(0.01)


def test_a_client_that_joins_late_gets_the_plan_and_the_pose_at_the_measurement_rate(tmp_path):
    """The plan's channels are written once, before the first task: a client that connects after the second task
    has started is sent their latest values when it subscribes (the live view's LATEST_VALUE), and gets the pose
    and /tf at the filter's measurement rate (the heading's 10 Hz), not the tick's 1 Hz."""
    proc, url = _serve_live(tmp_path)
    watcher = Joined(url)
    watcher.start()
    assert watcher.started.wait(60), (watcher.error, proc.poll())
    late = FoxgloveClient(url, LATE_WANTED)
    late.start()
    out, err = proc.communicate(timeout=600)
    late.join(timeout=10)
    assert proc.returncode == 0, out + err
    assert late.error is None, late.error
    log = read_all(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])
    got: dict[str, list] = {}
    for topic, log_time, payload in late.got:
        got.setdefault(topic, []).append((log_time, json.loads(payload)))
    poses = [t for t, _ in got.get("/nav/pose", [])]
    assert poses, sorted(got)
    for topic in ("/mission/plan", "/mission/plan_scene", "/mission/plan_geojson", "/mavlink/1/1/GPS_GLOBAL_ORIGIN",
                  "/mavlink/1/1/HOME_POSITION"):
        assert got.get(topic), (topic, sorted(got))
        assert got[topic][-1][1] == log[topic][-1][1], topic  # the newest value, as logged
        assert got[topic][0][0] < poses[0] - 1e9, topic  # written before the client joined (~5 vehicle s)
    logged_params = {d["param_id"]: d for _, d in log["/mavlink/1/1/PARAM_VALUE"]}
    assert {d["param_id"]: d for _, d in got["/mavlink/1/1/PARAM_VALUE"]} == logged_params
    span = (poses[-1] - poses[0]) / 1e9
    assert span >= 10 and len(poses) >= 10 * span, (len(poses), span)
    tf = [t for t, _ in got.get("/tf", [])]
    assert len(tf) >= 10 * span, (len(tf), span)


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
    assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"} <= kinds
    assert all(x.get_srcSystem() == 1 or (x.get_srcSystem(), x.get_srcComponent(), x.get_type()) ==
               (255, 191, "STATUSTEXT") for x in heard)  # the vehicle's frames, and murk's own progress texts
    topics = read_all(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])
    stats = topics["/gcs_udp/stats"][-1][1]
    assert stats["forwarded"] > 100
    answered = any(x.get_type() == "PARAM_VALUE" and x.param_id == "SIM_BUOYANCY" for x in heard)
    assert stats["passed"] == sent and answered  # a read reaches the vehicle either way (tests/test_gcs_udp.py)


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


def _layout_topics(node, out: set[str]) -> set[str]:
    """Every topic a Foxglove layout names: a key or a string value starting with '/' (a message path's topic
    ends at its first '.')."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k.startswith("/"):
                out.add(k.split(".", 1)[0])
            _layout_topics(v, out)
    elif isinstance(node, list):
        for v in node:
            _layout_topics(v, out)
    elif isinstance(node, str) and node.startswith("/"):
        out.add(node.split(".", 1)[0])
    return out


def test_every_topic_the_shipped_layout_names_is_in_a_demo_log(tmp_path):
    layouts = glob.glob(os.path.join(ROOT, "foxglove", "*.json"))
    assert layouts
    proc = subprocess.run([MURK, "run", "demo", "--lockstep", "--yes", "--quiet", "--log-dir", str(tmp_path)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = read_all(glob.glob(str(tmp_path / "*.mcap"))[0])
    for path in layouts:
        with open(path) as fh:
            layout = json.load(fh)
        named = _layout_topics(layout["configById"], set())
        assert named and not named - set(topics), (path, sorted(named - set(topics)))
        panels = layout["configById"]
        placed = json.dumps(layout["layout"])
        assert all(f'"{p}"' in placed for p in panels), path  # every configured panel is on the screen
        three_d = [c for p, c in panels.items() if p.startswith("3D!")]
        assert three_d and all(c["followTf"] in {d["child_frame_id"] for _, d in topics["/tf"]} for c in three_d)
        assert any("/mission/plan_scene" in c["topics"] for c in three_d)  # the plan in 3D
        assert any("/mission/plan_geojson" in c.get("topicColors", {}) for p, c in panels.items()
                   if p.startswith("map!"))  # ... and on the map
        plots = [json.dumps(c) for p, c in panels.items() if p.startswith("Plot!")]
        assert any("/nav/depth." in p for p in plots) and any("position_std" in p for p in plots)  # depth, error
        assert "/log" in topics and any(p.startswith("RosOut!") for p in panels)
