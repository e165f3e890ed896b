"""Issue 14, the engine's two points: the mode trace does not flip many times a second, and a mount pitch
that stays at its start value says why (the bundled drive has single-point fixes only: no RTK heights)."""

import math

from synth import make_truth, run, sensor_samples

from rtkdr.core import Engine, Params
from rtkdr.replay import params_for_drive, run_drive

DEG = math.pi / 180.0


def test_mode_does_not_flip_on_the_bundled_drive(comma_drive):
    result = run_drive(comma_drive, params_for_drive(comma_drive))
    mode = list(result.track.mode)
    changes = sum(a != b for a, b in zip(mode, mode[1:]))
    duration_s = result.track.t_s[-1] - result.track.t_s[0]
    assert changes <= duration_s / 5.0, changes  # before: gnss/blend several times a second (a fix every 0.1 s)


def test_mount_pitch_not_learned_is_explained(comma_drive):
    result = run_drive(comma_drive, params_for_drive(comma_drive))
    assert result.calibration_end.mount_pitch_rad == 0.0
    (note,) = [n for n in result.notes if n.startswith("mount pitch not learned")]
    assert "fix types 4, 5" in note


def test_mount_pitch_learned_leaves_no_note():
    """RTK heights on a hilly synthetic road with a 2 deg mount: learned, so nothing to explain."""
    truth = make_truth(240.0, lambda t: 15.0, lambda t: 0.0, slope_fn=lambda t: 0.04 * math.sin(t / 15.0))
    eng = Engine(Params())
    run(eng, sensor_samples(truth, mount_pitch_rad=2.0 * DEG, gnss_noise_m=0.01, seed=31))
    assert eng.calibration().mount_pitch_rad != 0.0
    assert eng.calibration_notes() == []
    no_imu = Engine(Params())
    run(no_imu, sensor_samples(truth, imu=False, gnss_noise_m=0.01, seed=31))
    assert no_imu.calibration_notes() == ["mount pitch not learned (no IMU samples): the slope uses the calibration it started with"]
