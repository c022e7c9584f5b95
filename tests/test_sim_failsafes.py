"""ArduSub's GCS and pilot-input failsafes, their actions, and which sysid they follow (lockstep)."""

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess, truth_depth

SUB_MODES = {name: number for number, name in mavutil.mode_mapping_sub.items()}  # ArduSub's, by name


def armed(sim, **kw) -> Client:
    c = Client(sim.port, **kw)
    c.run(3.0, manual=(0, 0, 500, 0))
    assert c.arm().result == mavlink.MAV_RESULT_ACCEPTED
    c.run(1.0, manual=(0, 0, 500, 0))
    return c


def texts(c, since=0):
    return [s.msg.text for s in c.of_type("STATUSTEXT", since)]


def test_gcs_loss_disarms_after_timeout():
    with SimProcess(seed=1, params={"FS_PILOT_INPUT": 0}) as sim:
        c = armed(sim)
        start = len(c.log)
        c.run(4.5, heartbeat=False)  # everything from the GCS stops (the lockstep clock goes on)
        assert c.latest("HEARTBEAT").base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        c.run(1.5, heartbeat=False)
        hb = c.latest("HEARTBEAT")
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink.MAV_STATE_CRITICAL
        assert "MYGCS: 255, heartbeat lost" in texts(c, start)  # ArduSub's text (failsafe.cpp)
        assert "Disarming motors" in texts(c, start)
        c.run(2.0)  # the GCS is back
        assert "GCS Failsafe Cleared" in texts(c, start)


def test_gcs_loss_action_depth_hold():
    with SimProcess(seed=1, params={"FS_PILOT_INPUT": 0, "FS_GCS_ENABLE": 3}) as sim:
        c = armed(sim)
        c.run(7.0, heartbeat=False)
        hb = c.latest("HEARTBEAT")
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 2
        assert hb.system_status == mavlink.MAV_STATE_CRITICAL


def test_manual_control_alone_keeps_the_gcs_failsafe_away():
    with SimProcess(seed=1, params={"FS_PILOT_INPUT": 0}) as sim:
        c = armed(sim)
        c.run(15.0, heartbeat=False, manual=(0, 0, 500, 0))
        hb = c.latest("HEARTBEAT")
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == mavlink.MAV_STATE_ACTIVE


def test_pilot_input_loss_disarms_and_shows_while_disarmed():
    with SimProcess(seed=1, params={"FS_PILOT_INPUT": 2}) as sim:
        c = armed(sim)
        start = len(c.log)
        c.run(2.5)  # heartbeats only
        assert c.latest("HEARTBEAT").base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        c.run(1.5)
        hb = c.latest("HEARTBEAT")
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink.MAV_STATE_CRITICAL  # and it stays visible while disarmed
        c.run(3.0)
        assert c.latest("HEARTBEAT").system_status == mavlink.MAV_STATE_CRITICAL
        assert "Lost manual control" in texts(c, start)
        c.run(1.0, manual=(0, 0, 500, 0))
        assert c.latest("HEARTBEAT").system_status == mavlink.MAV_STATE_STANDBY


def test_failsafes_follow_mav_gcs_sysid():
    with SimProcess(seed=1, params={"FS_PILOT_INPUT": 2}) as sim:
        c = Client(sim.port)  # sysid 255
        other = Client(sim.port, sysid=200, compid=190)
        assert c.set_param("SYSID_MYGCS", 200).param_value == 200
        assert c.get_param("MAV_GCS_SYSID") == 200
        for _ in range(30):
            other.manual(0, 0, 500, 0)
            other.heartbeat()
            c.step(100)
        assert c.arm().result == mavlink.MAV_RESULT_ACCEPTED
        for _ in range(40):  # only sysid 255 talks now: its heartbeats and sticks do not count
            c.manual(0, 0, 500, 0)
            c.heartbeat()
            c.step(100)
        hb = c.latest("HEARTBEAT")
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == 5


def test_leak_failsafe_surfaces():
    with SimProcess(seed=1, params={"FS_LEAK_ENABLE": 2}, extra=["--start", "0,0,5"]) as sim:
        c = armed(sim)
        c.set_mode("ALT_HOLD")
        c.set_param("SIM_LEAK", 1)
        c.run(15.0, manual=(0, 0, 500, 0))
        hb = c.latest("HEARTBEAT")
        # a leak is not among ArduSub's any_failsafe_triggered(): the vehicle surfaces without reporting CRITICAL;
        # at the surface SURFACE hands over to ALT_HOLD by itself (SURFACE_COMPLETE)
        modes = [s.msg.custom_mode for s in c.of_type("HEARTBEAT") if s.msg.get_srcComponent() == 1]
        assert SUB_MODES["SURFACE"] in modes
        assert hb.custom_mode == SUB_MODES["ALT_HOLD"] and hb.system_status == mavlink.MAV_STATE_ACTIVE
        assert truth_depth(c.latest("SIM_STATE")) < 0.3
        assert "Leak Detected" in texts(c)
