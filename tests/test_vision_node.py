"""The encoder node on a private loopback bus: every frame gets an answer, bad frames are `lost` with a reason,
garbage payloads are counted, and the node keeps tracking afterwards."""

from __future__ import annotations

import math
import threading
import time

import cv2
import numpy as np
import zenoh

from bridge import Deployment
from bridge import messages as m
from conftest import linked, put_raw, wait_for
from rig.camera import CameraConfig, SyntheticCamera
from vision.node import EncoderNode


def jpeg_frame(cam: SyntheticCamera, i: int, theta: float, t: float | None = None) -> m.CameraFrame:
    t = i / 30 if t is None else t
    ok, buf = cv2.imencode(".jpg", cam.render(theta, 0.0, t), [cv2.IMWRITE_JPEG_QUALITY, 95])
    return m.CameraFrame(t=t, source="sim", frame_index=i, width=cam.cfg.width, height=cam.cfg.height,
                         encoding="jpeg", data=buf.tobytes())


def test_encoder_node_answers_every_frame_and_survives_bad_ones(make_node):
    cam = SyntheticCamera(CameraConfig().replace(width=320, height=240, focal_px=380.0))
    rig, watcher, vision = make_node("rig"), make_node("watcher"), make_node("vision")
    angles: list[m.VisionAngle] = []
    jpegs: list[m.CameraFrame] = []
    watcher.subscribe(watcher.keys.vision_angle, lambda msg, _k: angles.append(msg), m.VisionAngle)
    watcher.subscribe(watcher.keys.vision_frame, lambda msg, _k: jpegs.append(msg), m.CameraFrame)
    EncoderNode(vision, jpeg_hz=10.0).track_bus_in_lockstep()  # every frame answered, none dropped
    raw = zenoh.open(Deployment(connect=[vision.deployment.rendezvous]).zenoh_config())
    linked(rig, rig.keys.camera_frame)  # each frame is put once: put before the encoder is known, it is gone
    linked(vision, vision.keys.vision_angle, vision.keys.vision_frame)
    theta = lambda i: 0.2 + math.radians(10.0) * i / 30  # noqa: E731
    sent = []
    for i in range(4):
        sent.append(jpeg_frame(cam, i, theta(i)))
    sent.append(m.CameraFrame(t=4 / 30, frame_index=4, width=320, height=240, encoding="raw-bgr8", data=b"\x01" * 99))
    sent.append(m.CameraFrame(t=5 / 30, frame_index=5, width=320, height=240, encoding="jpeg", data=b"\xff\xd8junk"))
    for i in range(6, 10):
        sent.append(jpeg_frame(cam, i, theta(i)))
    try:
        for i, msg in enumerate(sent):
            rig.publish(rig.keys.camera_frame, msg)
            if i == 5:
                put_raw(raw, rig.keys.camera_frame, b"{not a frame")
        wait_for(lambda: len(angles) >= len(sent), timeout=20)
        wait_for(lambda: vision.counters["decode_errors"] == 1)
    finally:
        raw.close()
    by_index = {a.frame_index: a for a in angles}
    assert sorted(by_index) == list(range(10))
    assert "raw frame of 99 bytes" in by_index[4].reason and by_index[4].lost and by_index[4].angle_deg is None
    assert "undecodable jpeg" in by_index[5].reason and by_index[5].angle_deg is None
    for i in (0, 1, 2, 3, 6, 7, 8, 9):
        a = by_index[i]
        assert not a.lost and a.source == "vision" and a.t == sent[i].t
        # Published angle is about SBF-Z: the camera's mirrored angle mapped back (sign -1, zero 0).
        assert abs(a.angle_deg - math.degrees(theta(i))) < 0.1
        assert a.camera_angle_deg == -a.angle_deg
    assert vision.counters["frames_lost"] == 2
    wait_for(lambda: jpegs)
    image = cv2.imdecode(np.frombuffer(jpegs[0].data, np.uint8), cv2.IMREAD_COLOR)
    assert jpegs[0].annotated and image.shape == (240, 320, 3)


def test_hil_vision_run_publishes_a_clip(make_node, endpoint, tmp_path):
    from conftest import run_hil
    from rig.camera_clip import write_clip

    clip = tmp_path / "c.avi"
    write_clip(clip, "spin10", duration=1.0, codec="mjpg", width=320, height=240)
    watcher = make_node("watcher")
    angles: list[m.VisionAngle] = []
    watcher.subscribe(watcher.keys.vision_angle, lambda msg, _k: angles.append(msg), m.VisionAngle)
    done = run_hil("vision", "run", "--source", str(clip), "--rendezvous", endpoint, "--jpeg-hz", "0", timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    wait_for(lambda: len(angles) == 30)
    assert all(not a.lost for a in angles)
    assert abs(angles[-1].angle_deg - (5.0 + 10.0 * 29 / 30)) < 0.1  # SBF-Z truth of the spin10 scenario


def test_fast_mode_encoder_is_in_lockstep(make_node):
    """In fast mode the encoder handles each frame inside its subscription, so the clock master, which settles
    every node's delivery ledger before a participant runs, never wakes one before the frames sent so far are
    answered: a participant waking every frame (10 ms steps, a frame every 4) has every earlier answer in hand."""
    from bridge import SimClock, SimClockMaster, make_clock

    cam = SyntheticCamera(CameraConfig().replace(width=320, height=240, focal_px=380.0))
    rig, vision, em = make_node("rig"), make_node("vision"), make_node("em")
    make_clock(vision, fast=True, participant=False)
    EncoderNode(vision, jpeg_hz=0).track_bus_in_lockstep()
    em_clock = SimClock(em)
    answered: set[int] = set()
    em.subscribe(em.keys.vision_angle, lambda msg, _k: answered.add(msg.frame_index), m.VisionAngle)
    seen: list[int] = []

    def participant() -> None:
        for k in range(15):
            if not em_clock.wait_until(0.04 * k):
                return
            seen.append(len(answered))

    linked(rig, rig.keys.camera_frame)
    linked(vision, vision.keys.vision_angle)
    master = SimClockMaster(rig, participants=("em",), members=("vision",))
    worker = threading.Thread(target=participant, daemon=True)
    worker.start()
    try:
        assert master.join(20)
        for k in range(57):
            t = k * 0.01
            if k % 4 == 0:
                rig.publish(rig.keys.camera_frame, jpeg_frame(cam, k // 4, 0.1 + 0.5 * t, t))
            assert master.wait_until(t)
        worker.join(20)
    finally:
        master.stop()
        em_clock.stop()
    assert seen == list(range(1, 16))  # at the wake at 0.04 k, frames 0..k are all answered


def test_rig_and_encoder_in_fast_mode_agree_with_truth(make_node, endpoint, tmp_path):
    """`hil rig run --fast` with its synthetic camera and `hil vision run --fast`, as the testbed runs them:
    the encoder's SBF-Z angle matches the simulator's truth at the same instants, for every frame."""
    import signal

    from conftest import run_hil, spawn_hil

    cfg = tmp_path / "rig.toml"
    cfg.write_text("[initial]\nangle_deg = 30.0\nrate_deg_s = 20.0\n\n[camera]\nwidth = 320\nheight = 240\n"
                   "focal_px = 380.0\n")
    watcher = make_node("watcher")
    truth: dict[float, float] = {}
    angles: list[m.VisionAngle] = []
    watcher.subscribe(watcher.keys.truth("sim"), lambda msg, _k: truth.__setitem__(round(msg.t, 6), msg.angle_deg),
                      m.TruthAttitude)
    watcher.subscribe(watcher.keys.vision_angle, lambda msg, _k: angles.append(msg), m.VisionAngle)
    vision = spawn_hil("vision", "run", "--fast", "--jpeg-hz", "0", "--rendezvous", endpoint)
    try:
        time.sleep(1.5)
        done = run_hil("rig", "run", "--fast", "--duration", "1.5", "--members", "vision", "--config", str(cfg),
                       "--rendezvous", endpoint, timeout=90)
        assert done.returncode == 0, done.stdout + done.stderr
        wait_for(lambda: len(angles) >= 45, timeout=20)
    finally:
        vision.send_signal(signal.SIGINT)
        vision.wait(timeout=10)
    errors = [a.angle_deg - truth[round(a.t, 6)] for a in angles if round(a.t, 6) in truth]
    assert len(errors) >= 44 and all(not a.lost for a in angles)
    assert max(abs(e) for e in errors) < 0.1, max(abs(e) for e in errors)
