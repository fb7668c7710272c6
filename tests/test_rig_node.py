"""The rig node on the bus: fast-mode lockstep is deterministic, commands act one step after their stamp,
real time publishes every channel at its rate, and bad input is counted and reported."""
import math
import threading
import time

import pytest

from bridge import messages as m
from bridge.clock import SimClock
from rig.config import RigConfig
from rig.node import RigNode

from conftest import linked, put_raw, wait_for


def _fast_session(make_node, name_suffix: str, seed: int, permit: bool = True):
    """Run the rig for 2 s in fast mode with a participant that fires a thruster at t = 0.5 and a fault at 1.0,
    and (`permit`) renews the thrust interlock's permit every 0.1 s, as the router does on each pressure sample."""
    rig_node, probe = make_node("rig", rig=f"r{name_suffix}"), make_node("probe", rig=f"r{name_suffix}")
    truth: list[m.TruthAttitude] = []
    gyro: list[m.Gyro] = []
    events: list[m.SessionEvent] = []
    probe.subscribe(probe.keys.truth("sim"), lambda msg, _k: truth.append(msg), m.TruthAttitude)
    probe.subscribe(probe.keys.gyro(2, "sim"), lambda msg, _k: gyro.append(msg), m.Gyro)
    probe.subscribe(probe.keys.session("event"), lambda msg, _k: events.append(msg), m.SessionEvent)
    rig = RigNode(rig_node, RigConfig.from_dict({"disturbances": {"vacuum": False}}), seed=seed, fast=True)
    clock = SimClock(probe, participant=True)
    time.sleep(0.3)   # let both sessions learn each other's subscribers, or early puts may be dropped

    def participant():
        for k in range(20):                     # a 10 Hz participant, like the FSW
            t = 0.1 * k
            clock.wait_until(t)
            probe.publish(probe.keys.interlock, m.Interlock(t=t, permit=permit, reason="test", limit_pa=0.01))
            if k == 0:   # declare the publishers early, as the FSW does by commanding every cycle (see rig/node.py)
                probe.publish(probe.keys.thruster_cmd, m.ThrusterCommand(t=t, levels=[0.0, 0.0]))
                probe.publish(probe.keys.fault, m.FaultInjection(t=t, target="mag", kind="bias", t_start=99.0))
            if k == 5:
                probe.publish(probe.keys.thruster_cmd, m.ThrusterCommand(t=t, levels=[1.0, 0.0]))
            if k == 10:
                probe.publish(probe.keys.fault, m.FaultInjection(t=t, target="gyro/2", kind="dead", t_start=1.2))
        probe.publish(probe.keys.clock_request, m.ClockRequest(t=2.0, node=probe.name, t_next=1e9))

    th = threading.Thread(target=participant, daemon=True)
    th.start()
    stats = rig.run(2.0, threading.Event(), participants=(probe.name,))
    th.join(5)
    wait_for(lambda: len(truth) == 200)
    clock.stop()
    return stats, truth, gyro, events, rig_node


def test_fast_mode_is_deterministic_and_commands_act_one_step_later(make_node):
    stats, truth, gyro, events, _ = _fast_session(make_node, "a", seed=3)
    assert stats.steps == 200
    rates = {round(msg.t, 6): msg.w[2] for msg in truth}
    # Stamped 0.5, applied from the step 0.51 -> 0.52: before it only the 1e-9 rad/s random-walk wander.
    assert rates[0.52] - rates[0.51] > 50 * abs(rates[0.51] - rates[0.5])
    assert all(g.rate_rad_s == 0.0 for g in gyro if g.t >= 1.2) and any(g.rate_rad_s != 0 for g in gyro)
    wait_for(lambda: any(e.kind == "fault_start" for e in events))
    _, truth_b, gyro_b, _, _ = _fast_session(make_node, "b", seed=3)
    assert [(x.t, x.q, x.w) for x in truth] == [(x.t, x.q, x.w) for x in truth_b]
    assert [(x.t, x.rate_rad_s) for x in gyro] == [(x.t, x.rate_rad_s) for x in gyro_b]


def test_real_time_publishes_every_channel_and_refuses_bad_input(make_node):
    rig_node, probe = make_node("rig"), make_node("probe")
    seen: dict[str, int] = {}
    events: list[m.SessionEvent] = []
    probe.subscribe(probe.keys.all, lambda msg, k: seen.__setitem__(k, seen.get(k, 0) + 1))
    probe.subscribe(probe.keys.session("event"), lambda msg, _k: events.append(msg), m.SessionEvent)
    rig = RigNode(rig_node, RigConfig(), seed=1)
    linked(probe, probe.keys.thruster_cmd, probe.keys.fault, probe.keys.lamp_cmd)  # or early puts are gone
    linked(rig_node, rig_node.keys.session("event"))
    stop = threading.Event()
    result = {}
    th = threading.Thread(target=lambda: result.setdefault("stats", rig.run(1.5, stop)), daemon=True)
    th.start()
    wait_for(lambda: rig.sim.t > 0.3)
    probe.publish(probe.keys.thruster_cmd, m.ThrusterCommand(t=time.time(), levels=[0.5, 0.5, 0.5]))
    probe.publish(probe.keys.fault, m.FaultInjection(t=time.time(), target="gyro/9", kind="dead"))
    probe.publish(probe.keys.lamp_cmd, m.LampCommand(t=time.time(), mode="circle", azimuth_deg=90.0, rate_deg_s=5.0))
    put_raw(probe, probe.keys.thruster_cmd, b"\x00garbage")
    th.join(10)
    stats = result["stats"]
    assert stats.steps == 150
    k = probe.keys
    wait_for(lambda: seen.get(k.mag("sim"), 0) >= 140 and seen.get(k.truth("sim"), 0) >= 140)  # still in flight
    for face in range(6):
        assert seen.get(k.sun(face, "sim"), 0) >= 12 and seen.get(k.gyro(face, "sim"), 0) >= 12
    assert seen[k.thrusters] >= 14
    assert seen[k.lamp] >= 14
    wait_for(lambda: rig_node.counters["commands_rejected"] == 2 and rig_node.counters["decode_errors"] == 1)
    assert sum(e.kind == "command_rejected" for e in events) == 2
    assert rig.sim.lamp.state(rig.sim.t).path_rate_deg_s == 5.0
    assert rig.sim.thrusters.commands == [0.0, 0.0]
    assert math.isfinite(rig.t0) and rig.t0 > 1e9     # real-time testbed time is Unix time


def test_fast_mode_camera_frames_at_the_camera_rate_and_blackout(make_node):
    import cv2
    import numpy as np

    rig_node, probe = make_node("rig"), make_node("probe")
    frames: list[m.CameraFrame] = []
    probe.subscribe(probe.keys.camera_frame, lambda msg, _k: frames.append(msg), m.CameraFrame)
    cfg = RigConfig.from_dict({"camera": {"width": 64, "height": 48, "fps": 10.0},
                               "faults": [{"target": "camera", "kind": "blackout", "start_s": 0.5}]})
    rig = RigNode(rig_node, cfg, fast=True)
    linked(rig_node, rig_node.keys.camera_frame)  # ten frames, each put once
    rig.run(1.0, threading.Event())
    wait_for(lambda: len(frames) == 10)
    assert [f.frame_index for f in frames] == list(range(10))
    assert [round(f.t, 6) for f in frames] == [round(0.1 * i, 6) for i in range(10)]
    images = [cv2.imdecode(np.frombuffer(f.data, np.uint8), cv2.IMREAD_COLOR) for f in frames]
    assert all(img.shape == (48, 64, 3) for img in images)
    assert all(img.max() > 50 for img in images[:5]) and all(img.max() <= 2 for img in images[5:])


def test_fast_mode_stops_on_request_while_waiting_for_a_participant(make_node):
    rig = RigNode(make_node("rig"), RigConfig(), fast=True)
    stop = threading.Event()
    threading.Timer(0.5, stop.set).start()
    t0 = time.monotonic()
    stats = rig.run(None, stop, participants=("nobody",))
    assert stats.steps == 0 and time.monotonic() - t0 < 3.0


def _reaction_session(make_node, suffix: str, delay_s: float, camera: bool
                      ) -> tuple[list[m.Lamp], list[m.CameraFrame], int]:
    """The rig in fast mode with a 2 Hz participant that pings at t = 0.5 and a node that answers the ping, after
    `delay_s` of wall time, with a lamp command: a reaction to a run, as an abort's HV off is to the EM's. Returns
    the lamp states, the camera frames and how many steps the rig redid."""
    rig_node, probe, other = (make_node(n, rig=f"x{suffix}") for n in ("rig", "probe", "limits"))
    lamps: list[m.Lamp] = []
    frames: list[m.CameraFrame] = []
    probe.subscribe(probe.keys.lamp, lambda msg, _k: lamps.append(msg), m.Lamp)
    probe.subscribe(probe.keys.camera_frame, lambda msg, _k: frames.append(msg), m.CameraFrame)
    cfg = {"disturbances": {"vacuum": False}, "camera": {"width": 64, "height": 48, "fps": 10.0}}
    rig = RigNode(rig_node, RigConfig.from_dict(cfg), seed=1, fast=True, camera=camera)
    SimClock(other, participant=False)

    def react(msg: m.SunSensor, _key: str) -> None:
        time.sleep(delay_s)
        other.publish(other.keys.lamp_cmd, m.LampCommand(t=msg.t, azimuth_deg=90.0))

    other.subscribe(other.keys.sun(2, "hw"), react, m.SunSensor)
    other.start()
    clock = SimClock(probe, participant=True)
    linked(probe, probe.keys.sun(2, "hw"), probe.keys.interlock)  # or early puts are gone
    linked(other, other.keys.lamp_cmd)
    linked(rig_node, rig_node.keys.lamp)

    def participant():
        for t in (0.0, 0.5, 1.0, 1.5):
            clock.wait_until(t)
            probe.publish(probe.keys.interlock, m.Interlock(t=t, permit=True, reason="test", limit_pa=0.01))
            if t == 0.5:
                probe.publish(probe.keys.sun(2, "hw"), m.SunSensor(t=t, source="hw", face=2, voltage_mv=1.0))
        probe.publish(probe.keys.clock_request, m.ClockRequest(t=2.0, node=probe.name, t_next=1e9))

    th = threading.Thread(target=participant, daemon=True)
    th.start()
    rig.run(2.0, threading.Event(), participants=(probe.name,))
    th.join(5)
    wait_for(lambda: lamps and lamps[-1].t >= 1.9 and len(frames) == (20 if camera else 0))
    clock.stop()
    return lamps, frames, rig_node.counters["steps_redone"]


@pytest.mark.parametrize("camera", [False, True], ids=["no-camera", "camera"])
def test_a_reaction_to_a_run_acts_at_the_same_step_however_long_it_takes(make_node, camera: bool):
    """While the fast clock settles a participant's run beside the rig's next steps, a command another node sent in
    reaction to the run makes the rig redo those steps: it acts from the step after the run (0.51; the lamp's
    10 Hz state shows it at 0.6), as if the rig had waited, whether it came at once or 0.3 s of wall time later.
    A camera frame rendered among the undone steps is rendered again: the frames, read noise and all, are the same."""
    moved, shots, redone = [], [], 0
    for suffix, delay_s in (("now", 0.0), ("late", 0.3)):
        lamps, frames, n = _reaction_session(make_node, f"{suffix}{int(camera)}", delay_s, camera)
        moved.append(round(min(x.t for x in lamps if x.azimuth_deg == 90.0), 6))
        shots.append([(f.frame_index, round(f.t, 6), f.data) for f in frames])
        redone += n
    assert moved == [0.6, 0.6]
    assert redone > 0  # the late reaction came after steps had been computed ahead
    assert shots[0] == shots[1] and [i for i, _t, _d in shots[0]] == list(range(20 if camera else 0))
