"""Bad input gives a clear error or a `lost` state with a reason, never an exception or a stale angle."""

from __future__ import annotations

import csv
import math

import cv2
import numpy as np
import pytest

from bridge.cli import main as hil
from rig.camera import CameraConfig, Occluder, SyntheticCamera
from rig.camera_clip import read_truth, write_clip
from vision import Calibration, Frame, SourceError, Tracker, open_source, open_video_file
from vision.offline import CSV_COLUMNS, calibrate

SMALL = CameraConfig().replace(width=320, height=240, focal_px=380.0)


def frames(cam: SyntheticCamera, n: int, rate_deg_s: float = 10.0, fps: float = 30.0):
    w = math.radians(rate_deg_s)
    return [Frame(i, i / fps, cam.render(0.1 + w * i / fps, w, i / fps)) for i in range(n)]


def camera_truth(cam: SyntheticCamera, i: int, rate_deg_s: float = 10.0, fps: float = 30.0) -> float:
    return cam.camera_angle_deg(0.1 + math.radians(rate_deg_s) * i / fps)


def test_missing_file_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SourceError, match="not found: .*nope.avi"):
        open_video_file(tmp_path / "nope.avi")
    assert hil(["vision", "track", str(tmp_path / "nope.avi"), "--csv", str(tmp_path / "o.csv")]) == 2
    assert "video file not found" in capsys.readouterr().err
    (tmp_path / "junk.avi").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(SourceError, match="cannot open"):
        open_video_file(tmp_path / "junk.avi")


def test_truncated_video_ends_early_without_crashing(tmp_path):
    path = tmp_path / "clip.avi"
    write_clip(path, "spin10", duration=1.0, codec="mjpg", width=320, height=240)
    data = path.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    tracker = Tracker()
    try:
        with open_video_file(cut) as source:
            out = [tracker.update(f) for f in source]
    except SourceError:  # a container whose index is gone may not open at all: also a clear answer
        return
    assert 0 < len(out) < 30
    assert sum(not m.lost for m in out) >= len(out) - 2


def test_wrong_size_white_frozen_and_unreadable_frames_are_lost_then_recovered():
    cam = SyntheticCamera(SMALL)
    good = frames(cam, 12)
    tracker = Tracker()
    for f in good[:5]:
        assert not tracker.update(f).lost
    bad = [
        (Frame(5, good[5].t, cv2.resize(good[5].image, (160, 120))), "frame size 160x120 differs from 320x240"),
        (Frame(6, good[6].t, np.full((240, 320, 3), 255, np.uint8)), "overexposed"),
        (Frame(7, good[7].t, good[4].image), None),  # an old frame again: not identical to the previous one
        (Frame(8, good[8].t, good[4].image), "frozen"),
        (Frame(9, good[9].t, None, "unreadable image 0009.png"), "unreadable image"),
        (Frame(10, good[10].t, np.zeros((240, 320), np.uint8)), "not an 8-bit BGR image"),
    ]
    for frame, reason in bad:
        m = tracker.update(frame)
        if reason is not None:
            assert m.lost and reason in m.reason and m.angle_deg is None
    m = tracker.update(good[11])
    assert not m.lost and abs(m.angle_deg - camera_truth(cam, 11)) < 0.05


def test_no_angle_with_one_dot_in_sight():
    cam = SyntheticCamera(SMALL)
    tracker = Tracker()
    for f in frames(cam, 3):
        tracker.update(f)
    hide = [cam.dot_pixel(n, 0.1) for n in ("red", "green", "yellow")]
    covered = SyntheticCamera(SMALL.replace(occluders=tuple(
        Occluder(u - 1, v, u + 1, v, width_px=40.0) for u, v in hide)))
    m = tracker.update(Frame(3, 0.1, covered.render(0.1)))
    assert m.lost and m.reason.startswith("only 1 trustworthy dot") and m.dots == ()
    noise = np.random.default_rng(1).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    assert tracker.update(Frame(4, 0.13, noise)).lost


def test_multi_turn_unwrap_at_high_rate():
    cam = SyntheticCamera(SMALL)
    tracker = Tracker()
    out = [tracker.update(f) for f in frames(cam, 100, rate_deg_s=150.0)]  # 500 deg in 3.3 s
    err = [m.angle_deg - camera_truth(cam, m.frame_index, 150.0) for m in out]
    assert max(abs(e) for e in err) < 0.2
    assert out[-1].angle_deg - out[0].angle_deg == pytest.approx(-150.0 * 99 / 30, abs=0.2)
    assert out[-1].rate_deg_s == pytest.approx(-150.0, abs=1.0)


def test_image_folder_with_a_corrupt_file(tmp_path):
    cam = SyntheticCamera(SMALL)
    for f in frames(cam, 4):
        cv2.imwrite(str(tmp_path / f"{f.index:04d}.png"), f.image)
    (tmp_path / "0002.png").write_bytes(b"not a png")
    tracker = Tracker()
    with open_source(str(tmp_path), fps=30.0) as source:
        out = [tracker.update(f) for f in source]
    assert [m.lost for m in out] == [False, False, True, False]
    assert out[2].reason == "unreadable image 0002.png"


def test_track_csv_columns_and_empty_angle_when_lost(tmp_path):
    clip = tmp_path / "b.avi"
    truth = read_truth(write_clip(clip, "blackout", duration=1.5, codec="mjpg", width=320, height=240))
    out = tmp_path / "track.csv"
    assert hil(["vision", "track", str(clip), "--csv", str(out)]) == 0
    with open(out, newline="") as f:
        reader = csv.reader(f)
        assert tuple(next(reader)) == CSV_COLUMNS
        rows = list(reader)
    assert len(rows) == len(truth["frame_index"])
    for row, black in zip(rows, truth["blackout"]):
        assert (row[2] == "") == bool(black)
        if black:
            assert float(row[3]) == 0.0 and row[4] == "0"


def test_calibration_round_trip_and_bad_files(tmp_path):
    clip = tmp_path / "spin.avi"
    write_clip(clip, "spin45", duration=1.5, codec="huffyuv", width=320, height=240)
    with open_video_file(clip) as source:
        cal = calibrate(source, sbf_zero_deg=12.5).calibration
    cal.save(tmp_path / "cal.toml")
    loaded = Calibration.load(tmp_path / "cal.toml")
    assert loaded.centre_px == pytest.approx(cal.centre_px, abs=1e-4)
    assert loaded.sbf_angle_deg(-10.0) == pytest.approx(22.5)
    truth = read_truth(clip.with_suffix(".csv"))
    tracker = Tracker(loaded)
    with open_video_file(clip) as source:
        err = [m.angle_deg - a for m, a in zip((tracker.update(f) for f in source), truth["camera_angle_deg"])]
    assert np.sqrt(np.mean(np.square(err))) < 0.05
    bad = tmp_path / "bad.toml"
    bad.write_text("[calibration]\nsbf_sign = 2\n[dots.red]\nx = 1\ny = 2\nhue_deg = 0\n[dots.blue]\nx = 1\ny = 'a'\n")
    with pytest.raises(ValueError, match=r"bad.toml: dots.blue.y must be a finite number"):
        Calibration.load(bad)
    with pytest.raises(ValueError, match="calibration file not found"):
        Calibration.load(tmp_path / "none.toml")


def test_dead_live_camera_gives_error_frames_not_the_end():
    from vision.sources import CaptureSource

    class DeadCapture:
        def get(self, _prop):
            return 0.0

        def grab(self):
            return False

        def release(self):
            pass

    clock = iter(range(100))
    source = CaptureSource(DeadCapture(), "device 9", now=lambda: float(next(clock)))
    source.RETRY_S = 0.0
    tracker = Tracker()
    out = [tracker.update(source.read()) for _ in range(3)]
    assert [m.reason for m in out] == ["camera delivered no frame"] * 3
    assert [m.t for m in out] == [0.0, 1.0, 2.0]


def test_real_time_bus_queue_drops_the_oldest_and_says_so():
    from vision.sources import QueueSource

    drops = []
    q = QueueSource(maxsize=2, timeout=0.01, on_drop=lambda: drops.append(1))
    for i in range(5):
        q.put(Frame(i, i / 30, None, "x"))
    assert [q.read().index, q.read().index, q.read()] == [3, 4, None]
    assert len(drops) == 3


def test_a_stray_blob_of_a_dot_colour_is_not_taken_for_the_dot():
    cam = SyntheticCamera(SMALL)
    tracker = Tracker()
    for f in frames(cam, 3):
        tracker.update(f)
    image = cam.render(0.1 + math.radians(10.0) * 30 / 30)
    cv2.circle(image, (30, 30), 8, (40, 45, 205), -1, cv2.LINE_AA)  # a red sticker off the plate
    black = Frame(3, 0.1, np.zeros_like(image))
    assert tracker.update(black).lost  # forget the prediction: the next frame needs a full-frame search
    for i in range(4, 10):
        tracker.update(Frame(i, i / 30, np.zeros_like(image)))
    m = tracker.update(Frame(10, 1.0, image))
    assert not m.lost and "red" in m.dots
    assert math.dist(m.positions["red"], cam.dot_pixel("red", 0.1 + math.radians(10.0))) < 0.5
    assert abs(m.angle_deg - camera_truth(cam, 30)) < 0.05
