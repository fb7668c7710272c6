"""The encoder against the synthetic camera's ground truth, through real video files (640x480, 30 fps).

Claims (issue 4): RMS angle error <= 0.05 deg on lossless clips and <= 0.1 deg on MJPG, with no calibration
file (self-calibration); no angle on frames where it cannot see; back within three frames after a dropout.
"""

from __future__ import annotations

import numpy as np
import pytest

from rig.camera_clip import render_scenario, write_truth, write_video, read_truth
from vision import Tracker, open_video_file

SCENARIOS = ("static", "spin10", "spin45", "slew", "lighting-ramp", "occlusion", "glare", "blackout")
LIMIT_DEG = {"huffyuv": 0.05, "mjpg": 0.1}
DURATION_S = 2.5


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """Each scenario rendered once, written with both codecs on first use."""
    root, made = tmp_path_factory.mktemp("clips"), {}

    def get(scenario: str, codec: str):
        if scenario not in made:
            frames, rows, fps = render_scenario(scenario, DURATION_S)
            write_truth(root / f"{scenario}.csv", rows)
            for c in LIMIT_DEG:
                write_video(root / f"{scenario}_{c}.avi", frames, fps, c)
            made[scenario] = read_truth(root / f"{scenario}.csv")
        return root / f"{scenario}_{codec}.avi", made[scenario]

    return get


def track(path):
    tracker = Tracker()
    with open_video_file(path) as source:
        return [tracker.update(f) for f in source]


@pytest.mark.parametrize("codec", list(LIMIT_DEG))
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_angle_accuracy_and_honesty(clips, scenario, codec):
    path, truth = clips(scenario, codec)
    out = track(path)
    assert len(out) == len(truth["frame_index"])
    angle = np.array([np.nan if m.lost else m.angle_deg for m in out])
    visible = truth["visible_dots"]
    # Never an angle where fewer than two dots can be seen.
    blind = visible < 2
    assert np.isnan(angle[blind]).all()
    # Wherever two or more dots are visible, an angle, except for at most 2 frames after a dropout.
    since_dropout = np.zeros(len(visible), int)
    for i in range(1, len(visible)):
        since_dropout[i] = since_dropout[i - 1] + 1 if not blind[i] else 0
    since_dropout[~blind & (np.cumsum(blind) == 0)] = 99  # before any dropout: must be there from frame 0
    must_see = ~blind & (since_dropout >= 3)
    missing = np.flatnonzero(must_see & np.isnan(angle))
    assert missing.size == 0, [(i, out[i].reason) for i in missing[:5]]
    err = angle[~np.isnan(angle)] - truth["camera_angle_deg"][~np.isnan(angle)]
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms <= LIMIT_DEG[codec], f"{scenario}/{codec}: RMS {rms:.4f} deg"
    assert np.abs(err).max() <= 3 * LIMIT_DEG[codec]


def test_blackout_recovers_within_three_frames(clips):
    path, truth = clips("blackout", "huffyuv")
    out = track(path)
    black = truth["blackout"].astype(bool)
    assert all(out[i].reason == "black frame" for i in np.flatnonzero(black))
    ends = np.flatnonzero(black[:-1] & ~black[1:]) + 1
    assert len(ends) == 2
    for e in ends:
        assert not out[e + 2].lost  # the third frame after the dropout at the latest
        assert not out[e].lost  # in fact the first: a full-frame search finds the plate at once


def test_occluded_dot_returns_to_the_fit(clips):
    path, truth = clips("occlusion", "huffyuv")
    out = track(path)
    used = np.array([len(m.dots) for m in out])
    visible = truth["visible_dots"]
    assert used.min() == 2 and (used <= visible).all()  # a hidden dot is never "used"
    back = np.flatnonzero((visible[1:] == 4) & (visible[:-1] < 4)) + 1
    assert len(back) >= 1
    for b in back:
        assert (used[b : b + 3] == 4).any()


def test_self_calibration_finds_the_rotation_axis(clips):
    from rig.camera_clip import scenario_camera

    path, _ = clips("spin45", "huffyuv")
    tracker = Tracker()
    with open_video_file(path) as source:
        for f in source:
            tracker.update(f)
    cam, _ = scenario_camera("spin45", DURATION_S)
    assert tracker.centre_px is not None
    assert np.hypot(*np.subtract(tracker.centre_px, cam.axis_pixel())) < 0.5
