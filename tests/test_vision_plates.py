"""The encoder on plates it has never seen, rendered by a second, independent renderer (tests/plate_render.py, not
rig/camera.py): white card with ink, dark anodised metal with stickers and shiny edges, LEDs; 3 to 6 hues in any
order and place; dots 8 to 40 px; screws, a label, a cable on the plate; a cluttered background with blobs in the
dots' own hues; lamp drift, flicker and colour drift; vignetting; lens distortion; 45 deg/s; mirrored or not.
Every clip goes through a real video file (lossless HuffYUV and MJPG) read back with the vision sources.

Claims (issue 14): with no calibration file, RMS <= 0.05 deg lossless and <= 0.1 deg MJPG, an angle on >= 99 % of
the frames (all show at least two dots), zero false angles (none off by more than 0.5 deg); `calibrate` learns
each layout to within 0.5 px; a colour seen twice and a layout that does not fit are lost, not guessed; a jump
in frame time never counts turns.  The camera angle's zero is the plate's own (a calibration constant measured
on the rig), so errors are taken about their median.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from bridge.cli import main as hil
from plate_render import MATRIX, Scene, render_clip, write_clip
from vision import Calibration, Frame, Tracker, open_video_file
from vision.fit import rigid_fit
from vision.offline import calibrate, track

LIMIT_DEG = {"huffyuv": 0.05, "mjpg": 0.1}
FALSE_DEG = 0.5


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """Each scene rendered once, written with a codec on first use."""
    root, rendered, written = tmp_path_factory.mktemp("plates"), {}, {}

    def get(name: str, codec: str, scene: Scene | None = None):
        if name not in rendered:
            rendered[name] = render_clip(scene or MATRIX[name])
        if (name, codec) not in written:
            written[name, codec] = write_clip(rendered[name], root / f"{name}_{codec}.avi", codec)
        return written[name, codec], rendered[name]

    return get


def errors(angles: np.ndarray, truth: np.ndarray) -> np.ndarray:
    ok = ~np.isnan(angles)
    err = angles[ok] - truth[ok]
    return err - np.median(err)


@pytest.mark.parametrize("codec", list(LIMIT_DEG))
@pytest.mark.parametrize("name", list(MATRIX))
def test_an_unseen_plate_is_learnt_and_tracked(clips, name, codec):
    path, clip = clips(name, codec)
    with open_video_file(path) as source:
        out = list(track(source))
    assert len(out) == len(clip.frames)
    assert out[0].note.startswith("no calibration file: learnt the plate from the first")
    angle = np.array([np.nan if m.lost else m.angle_deg for m in out])
    coverage = float(np.mean(~np.isnan(angle)))
    assert coverage >= 0.99, [(m.frame_index, m.reason) for m in out if m.lost][:5]
    err = errors(angle, clip.camera_angle_deg)
    assert np.abs(err).max() <= FALSE_DEG  # no false angle
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms <= LIMIT_DEG[codec], f"{name}/{codec}: RMS {rms:.4f} deg"


def layout_error_px(cal: Calibration, clip) -> float:
    """Worst residual of the learnt pattern fitted (rigidly) onto the true dot pixels, over the clip."""
    template = np.array(list(cal.dots.values()))
    worst = 0.0
    for k in range(0, len(clip.frames), 4):
        truth = np.column_stack([clip.dot_pixels[k][:, 0], -clip.dot_pixels[k][:, 1]])
        fits = (rigid_fit(template, truth[list(order)]) for order in itertools.permutations(range(len(truth))))
        worst = max(worst, float(min(fits, key=lambda f: f.rms).residuals.max()))
    return worst


@pytest.mark.parametrize("name", list(MATRIX))
def test_calibrate_learns_the_layout(clips, name):
    path, clip = clips(name, "huffyuv")
    with open_video_file(path) as source:
        result = calibrate(source, turn="+z")
    cal = result.calibration
    assert len(cal.dots) == len(clip.dots)
    assert layout_error_px(cal, clip) <= 0.5
    # The SBF sign from the turn: seen from below a +Z turn is clockwise in the image.
    assert cal.sbf_sign == (-1 if clip.scene.mirrored else 1)
    if abs(result.turn_deg) >= 20:
        assert math.dist(cal.centre_px, clip.axis_pixel) < 1.0
    if clip.scene.kind != "led":  # an LED's size is its glow's, not its package's
        true = sorted(clip.dot_area_px)
        assert np.allclose(sorted(cal.areas.values()), true, rtol=0.12)
    assert result.picture.shape == clip.frames[0].shape


def test_calibrate_cli_writes_the_file_and_the_picture(clips, tmp_path, capsys):
    path, clip = clips("card6-small", "mjpg")
    rig = tmp_path / "rig.toml"
    rig.write_text("[initial]\nrate_deg_s = -10.0\n")  # the rig turned -Z: the other sign than --turn +z
    out = tmp_path / "cal.toml"
    assert hil(["vision", "calibrate", str(path), "-o", str(out), "--rig-config", str(rig)]) == 0
    text = capsys.readouterr().out
    assert "wrote" in text and "cal.png" in text
    cal = Calibration.load(out)
    assert cal.sbf_sign == -1 and len(cal.dots) == 6 and len(cal.areas) == 6
    import cv2

    assert cv2.imread(str(tmp_path / "cal.png")).shape == (480, 640, 3)
    tracker = Tracker(cal)
    with open_video_file(path) as source:
        out_m = [tracker.update(f) for f in source]
    err = errors(np.array([np.nan if m.lost else m.angle_deg for m in out_m]), clip.camera_angle_deg)
    assert sum(not m.lost for m in out_m) == len(out_m) and np.sqrt(np.mean(err**2)) <= 0.1
    assert hil(["vision", "calibrate", str(path), "-o", str(out), "--turn", "+z", "--frames", "2"]) == 2
    assert "too little to tell the direction" in capsys.readouterr().err  # 2 frames at 10 deg/s: at rest


def test_a_still_frame_is_learnt_with_less(clips):
    path, clip = clips("card-still", "huffyuv", MATRIX["card4-spin45"].with_(motion="static", seconds=0.2))
    with open_video_file(path) as source:
        frame = next(iter(source))
    one = [frame]
    result = calibrate(iter(one))
    cal = result.calibration
    assert len(cal.dots) == 4 and cal.centre_px is None
    assert layout_error_px(cal, clip) <= 0.5
    assert "at rest" in cal.notes["learnt"]
    with pytest.raises(ValueError, match="too little to tell the direction"):
        calibrate(iter(one), turn="+z")


def test_a_colour_seen_twice_is_refused_not_guessed(clips):
    scene = MATRIX["card4-spin45"].with_(hues=("red", "green", "red", "blue"), seconds=1.0, seed=11)
    path, clip = clips("twins", "huffyuv", scene)
    with open_video_file(path) as source:
        out = list(track(source))
    assert all(m.lost for m in out)
    assert "two dots of one colour" in out[-1].reason
    with open_video_file(path) as source, pytest.raises(ValueError, match="no plate learnt"):
        calibrate(source)


def test_a_layout_that_does_not_fit_is_lost(clips):
    """The same plate seen mirrored (a calibration made from above, used from below): every pair of dots keeps
    its distance, so two dots alone fit, but never one pose for three: lost, never a wrong angle."""
    path, clip = clips("metal5-spin45", "huffyuv")
    with open_video_file(path) as source:
        cal = calibrate(source).calibration
    flipped = Calibration(**{**cal.__dict__, "dots": {n: (x, -y) for n, (x, y) in cal.dots.items()},
                             "centre_px": None})
    tracker = Tracker(flipped)
    with open_video_file(path) as source:
        out = [tracker.update(f) for f in source]
    assert all(m.lost for m in out)
    assert any("layout fits two places" in m.reason or "layout does not fit" in m.reason for m in out)


def test_a_jump_in_frame_time_never_counts_turns(clips):
    """A gap (10 s with no frame) or a step back in frame time: the turn count restarts instead of being carried
    by the rate (which at 45 deg/s would have counted more than a turn across the gap)."""
    path, clip = clips("card4-spin45", "huffyuv")
    with open_video_file(path) as source:
        frames = list(source)
    tracker = Tracker(calibrate(iter(frames)).calibration)
    before = [tracker.update(f) for f in frames[:30]]
    assert not before[-1].lost and before[-1].rate_deg_s == pytest.approx(-45.0, abs=1.0)
    gap = tracker.update(Frame(30, frames[30].t + 10.0, frames[30].image))
    assert "time jump (+10.0" in gap.note and not gap.lost
    assert -180.0 < gap.angle_deg <= 180.0  # the wrapped angle: no turns counted from 10 s x 45 deg/s
    assert gap.rate_deg_s is None
    back = tracker.update(Frame(31, frames[31].t, frames[31].image))  # now 10 s back
    assert "time jump (-" in back.note and -180.0 < back.angle_deg <= 180.0
    after = tracker.update(Frame(32, frames[32].t, frames[32].image))
    assert after.note is None
    step = (after.angle_deg - back.angle_deg + 180) % 360 - 180
    assert step == pytest.approx(clip.camera_angle_deg[32] - clip.camera_angle_deg[31], abs=0.05)
