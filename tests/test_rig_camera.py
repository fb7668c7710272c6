"""The synthetic camera: written clips read back frame for frame; the picture obeys its geometry."""

import math

import cv2
import numpy as np
import pytest

from rig.camera import CameraConfig, SyntheticCamera
from rig.camera_clip import SCENARIOS, read_truth, write_clip


@pytest.mark.parametrize("codec", ["ffv1", "mjpg"])
def test_clip_read_back_matches_truth_count_and_timing(tmp_path, codec):
    out = tmp_path / f"clip_{codec}.avi"
    truth = read_truth(write_clip(out, "spin45", duration=1.5, codec=codec, width=160, height=120))
    cap = cv2.VideoCapture(str(out))
    assert cap.isOpened()
    times, frames = [], []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        times.append(cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0)
        frames.append(frame)
    cap.release()
    assert len(frames) == len(truth["frame_index"]) == 45
    assert np.allclose(times, truth["t_seconds"], atol=1e-3)
    assert frames[0].shape == (120, 160, 3)
    if codec == "ffv1":  # lossless: the file holds exactly what the renderer made
        cam = SyntheticCamera(CameraConfig().replace(width=160, height=120, focal_px=190.0))
        first = cam.render(math.radians(truth["theta_deg"][0]), math.radians(truth["omega_deg_s"][0]), 0.0)
        assert np.array_equal(first, frames[0])


def _red_centroid(img: np.ndarray) -> tuple[float, float]:
    b, g, r = (img[..., i].astype(float) for i in range(3))
    w = np.clip(r - np.maximum(g, b) - 40, 0, None)
    v, u = np.nonzero(w)
    return float((u * w[v, u]).sum() / w[v, u].sum()), float((v * w[v, u]).sum() / w[v, u].sum())


def test_dot_lands_where_the_geometry_says_and_turns_mirrored():
    cam = SyntheticCamera(CameraConfig(noise_sigma=0.0, vignetting=0.0))
    for theta in (0.0, 0.4, 2.0):
        u, v = _red_centroid(cam.render(theta))
        pu, pv = cam.dot_pixel("red", theta)
        assert math.hypot(u - pu, v - pv) < 0.05
    # Seen from below, +theta (counter-clockwise from +Z) turns the dot clockwise in the image.
    au, av = cam.axis_pixel()
    a0 = math.atan2(-(cam.dot_pixel("red", 0.0)[1] - av), cam.dot_pixel("red", 0.0)[0] - au)
    a1 = math.atan2(-(cam.dot_pixel("red", 0.1)[1] - av), cam.dot_pixel("red", 0.1)[0] - au)
    assert a1 - a0 == pytest.approx(-0.1, abs=0.01)
    assert cam.camera_angle_deg(0.1) == pytest.approx(-math.degrees(0.1))


def test_motion_blur_spreads_the_dot_along_its_path():
    cam = SyntheticCamera(CameraConfig(noise_sigma=0.0, exposure_s=0.05, defocus_px=0.0))
    still, moving = cam.render(1.0, 0.0), cam.render(1.0, math.radians(90.0))
    mask = lambda im: (im[..., 2].astype(int) - im[..., 1] > 60).sum()  # noqa: E731
    assert mask(moving) > 1.1 * mask(still)
    assert math.dist(_red_centroid(moving), _red_centroid(still)) < 0.3  # exposure centred on t


def test_scenarios_hide_what_they_claim():
    truth = {}
    for name in ("occlusion", "blackout"):
        cam_frames = []
        from rig.camera_clip import scenario_camera

        cam, traj = scenario_camera(name, 3.0, width=320, height=240)
        for i in range(90):
            t = i / 30.0
            cam_frames.append(len(cam.visible_dots(traj(t)[0], t)))
        truth[name] = cam_frames
    assert min(truth["occlusion"]) == 2 and 3 in truth["occlusion"] and truth["occlusion"][0] == 4
    assert truth["blackout"].count(0) == 10
    assert set(SCENARIOS) >= {"static", "spin10", "spin45", "slew", "lighting-ramp", "occlusion", "glare", "blackout"}


def test_config_rejects_unknown_and_bad_keys():
    with pytest.raises(ValueError, match="unknown key 'widht'"):
        CameraConfig.from_dict({"widht": 320})
    with pytest.raises(ValueError, match="'fps'"):
        CameraConfig.from_dict({"fps": -1})
    with pytest.raises(ValueError, match="'width'"):
        CameraConfig.from_dict({"width": "wide"})
    assert CameraConfig.from_dict({"width": 320, "axis_offset_mm": [1, 2]}).axis_offset_mm == (1.0, 2.0)


def test_aruco_plate_reads_correctly_from_below_at_the_camera_angle():
    cam = SyntheticCamera(CameraConfig(plate="aruco", noise_sigma=0.0))
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    for theta in (0.0, 0.7, -2.0):
        corners, ids, _ = detector.detectMarkers(cam.render(theta))
        assert ids is not None and ids.ravel().tolist() == [cam.cfg.aruco_id]
        c = corners[0].reshape(4, 2)
        top = c[1] - c[0]  # the marker's x axis: first to second corner
        angle = math.degrees(math.atan2(-top[1], top[0]))
        assert (angle - cam.camera_angle_deg(theta) + 180) % 360 - 180 == pytest.approx(0.0, abs=0.5)


def test_read_noise_has_its_sigma_is_fresh_every_frame_and_fixed_by_the_seed():
    cfg = CameraConfig(width=160, height=120, focal_px=190.0, noise_sigma=2.0, seed=3)
    a, b = SyntheticCamera(cfg), SyntheticCamera(cfg)
    frames = [a.render(0.2, 0.1, i / 10) for i in range(3)]
    assert all(np.array_equal(f, b.render(0.2, 0.1, i / 10)) for i, f in enumerate(frames))  # the seed fixes it
    still = SyntheticCamera(cfg.replace(noise_sigma=0.0)).render(0.2, 0.1, 0.0)
    for f in frames:
        diff = f.astype(float) - still
        assert 1.9 < diff.std() < 2.2 and abs(diff.mean()) < 0.1  # rounded Gaussian of sigma 2 DN, unbiased
    assert not np.array_equal(frames[0], frames[1])  # a live sensor's noise never repeats
    d01 = (frames[0].astype(float) - still).ravel()
    d12 = (frames[1].astype(float) - still).ravel()
    assert abs(np.corrcoef(d01, d12)[0, 1]) < 0.05  # frame to frame, independent
    other = SyntheticCamera(cfg.replace(seed=4)).render(0.2, 0.1, 0.0)
    assert not np.array_equal(other, frames[0])
