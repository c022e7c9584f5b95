"""MAVLink 2 signing on the simulator as ArduPilot does it: with a key (a key file here), its UDP links take only
frames signed with it, newer than the last of their stream; what it sends is signed; refusals are counted and
reported by STATUSTEXT. The TCP server plays ArduPilot's SERIAL0 and still takes unsigned frames."""

from __future__ import annotations

import os
import socket
import time

from fakevehicle import packed
from harness import murk, murk_run
from logread import read_all
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import SimProcess

from vehicle_sim.signing import BAD, OK, OLD, UNSIGNED, Signing

KEY = bytes(range(1, 33))
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


class UdpStation:
    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.vehicle: tuple | None = None
        self.reader = mavlink.MAVLink(None)
        self.reader.signing.secret_key = KEY  # frames the vehicle sends must verify with our key
        self.frames: list = []

    def read(self, seconds: float) -> list:
        end, got = time.monotonic() + seconds, []
        while time.monotonic() < end:
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            self.vehicle = addr
            got += [m for m in self.reader.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        self.frames += got
        return got

    def send(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.vehicle)

    def acks(self, got) -> list[int]:
        return [m.result for m in got if m.get_type() == "COMMAND_ACK" and m.command == ARM]


def arm_frame(mav: mavlink.MAVLink) -> bytes:
    return packed(mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 2989, 0, 0, 0, 0, 0), mav)


def test_over_udp_only_fresh_signed_frames_are_obeyed(tmp_path):
    key_file = tmp_path / "vehicle.key"
    key_file.write_text(KEY.hex() + "\n")
    os.chmod(key_file, 0o600)
    gcs = UdpStation()
    with SimProcess(seed=1, lockstep=False, speedup=1.0, params={"FS_PILOT_INPUT": 0},
                    extra=["--out", f"udpout:127.0.0.1:{gcs.port}", "--signing-key", str(key_file)]):
        first = gcs.read(1.0)
        assert first and all(m._signed for m in first)  # everything it sends is signed with the key, and verifies
        unsigned = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        gcs.send(arm_frame(unsigned))
        assert gcs.acks(gcs.read(0.5)) == []  # refused: no answer
        signer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        signer.signing.secret_key, signer.signing.sign_outgoing = KEY, True
        signer.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        frame = arm_frame(signer)
        gcs.send(frame)
        assert gcs.acks(gcs.read(0.5)) == [mavlink.MAV_RESULT_ACCEPTED]
        gcs.send(frame)  # the replay of the frame it has just accepted
        got = gcs.read(1.5)
        assert gcs.acks(got) == []
        texts = [m.text for m in gcs.frames if m.get_type() == "STATUSTEXT" and m.text.startswith("Signing")]
        assert texts and texts[-1] == "Signing refused: 1 unsigned 0 bad 1 old", texts


def test_the_check_refuses_forgeries_before_they_move_a_streams_clock():
    s = Signing()
    s.set_key(KEY)
    signer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    signer.signing.secret_key, signer.signing.sign_outgoing = KEY, True
    signer.signing.timestamp = s.timestamp
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    good = packed(hb, signer)
    forged = bytearray(packed(hb, signer))
    forged[-12:-6] = (2 ** 48 - 1).to_bytes(6, "little")  # a far-future timestamp, signature now wrong
    assert s.check(bytes(forged)) == BAD and s.check(good) == OK and s.check(good) == OLD
    assert s.check(packed(hb, signer)) == OK  # the stream goes on: the forgery did not move its clock
    assert s.check(packed(hb, mavlink.MAVLink(None, srcSystem=255, srcComponent=190))) == UNSIGNED
    s.set_key(bytes(32))  # all zeros: signing off
    assert not s.active


def test_murk_installs_a_key_and_flies_signed(tmp_path):
    """murk keys new / install, then a lockstep flight with --signing-key against a simulator that refuses every
    unsigned frame on every link (--sign-all-links, murk's own option): every frame murk sends was signed."""
    key = tmp_path / "rov.key"
    assert murk("keys", "new", str(key)).returncode == 0
    assert oct(os.stat(key).st_mode & 0o777) == "0o600" and len(bytes.fromhex(key.read_text().strip())) == 32
    again = murk("keys", "new", str(key))
    assert again.returncode == 1 and "File exists" in again.stderr  # never over a key
    (tmp_path / "m.yaml").write_text("name: signed\ntasks:\n  - {kind: hold, duration: 3}\n")
    with SimProcess(seed=2, extra=["--sign-all-links"]) as sim:
        inst = murk("keys", "install", str(key), "--connect", f"tcp:127.0.0.1:{sim.port}", timeout=120)
        assert inst.returncode == 0, inst.stdout + inst.stderr
        proc, log = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{sim.port}",
                             "--lockstep", "--signing-key", str(key), timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = read_all(log)
    texts = [d["text"] for _, d in topics.get("/mavlink/1/1/STATUSTEXT", [])]
    assert not any(t.startswith("Signing refused") for t in texts), texts  # every frame murk sent was signed
    assert key.read_text().strip() not in open(log, "rb").read().hex()  # the key is not in the log


def test_murks_own_check_lets_no_forgery_move_a_streams_clock():
    """What murk receives: a forged frame with a far-future timestamp must not make the vehicle's genuine frames
    "old" (pymavlink's own check records the timestamp before the signature, and would); a replay is refused."""
    from autonomy import signed_receive

    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    vehicle.signing.secret_key, vehicle.signing.sign_outgoing = KEY, True
    vehicle.signing.timestamp = int((time.time() - 1420070400) * 100_000)
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3)
    forged = bytearray(packed(hb, vehicle))
    forged[-12:-6] = (2 ** 48 - 1).to_bytes(6, "little")  # signature now wrong
    genuine = packed(hb, vehicle)

    def parser(ours: bool) -> mavlink.MAVLink:
        mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        mav.signing.secret_key, mav.signing.timestamp = KEY, vehicle.signing.timestamp
        if ours:
            signed_receive.install(mav)
        return mav

    def kinds(mav, frame) -> list[str]:
        try:
            return [m.get_type() for m in mav.parse_buffer(frame) or []]
        except mavlink.MAVError as exc:  # "Invalid signature": the link's receive loop counts it as bad data
            return [f"refused: {exc}"]

    plain, ours = parser(False), parser(True)
    refused = ["refused: Invalid signature"]
    assert kinds(plain, bytes(forged)) == refused and kinds(plain, genuine) == refused  # pymavlink alone: deaf
    assert kinds(ours, bytes(forged)) == refused and kinds(ours, genuine) == ["HEARTBEAT"]
    assert kinds(ours, genuine) == refused  # the replay of the frame it has just taken
    assert kinds(ours, packed(hb, vehicle)) == ["HEARTBEAT"]  # the stream goes on
    assert kinds(ours, packed(hb, mavlink.MAVLink(None, srcSystem=1, srcComponent=1))) == refused  # unsigned
