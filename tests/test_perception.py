"""haptic_pin.perception: the shipped pen-hold threshold against the values its source reports
(Israr, Choi & Tan 2006, as quoted in the data file's comments), the displacement-to-force
conversion against a hand calculation, and the force threshold's shape against the one the
source reports only graphically (U-shaped, lowest near 160 Hz)."""

import numpy as np
import pytest

from haptic_pin.perception import force_from_displacement, pen_hold_threshold

# The source's numbers (the data file's comments; Sec. III of the paper): [Hz] -> [um, peak]
REPORTED_DISPLACEMENT = {10.0: 26.0, 20.0: 8.5, 320.0: 0.06}
MEAN_SLOPE = -13.0  # [dB/octave] of the displacement threshold, 10 to 160 Hz
IMPEDANCE_DB = (-38.0, -36.0)  # [dB re 1 N s/mm] below 40 Hz
SLOPES = ((40.0, 80.0, -7.0), (80.0, 160.0, -16.0), (160.0, 320.0, 0.0), (320.0, 500.0, 16.0))  # dB/octave


@pytest.fixture(scope="module")
def threshold():
    return pen_hold_threshold()


def test_the_table_holds_the_reported_displacement_thresholds(threshold):
    f, x = threshold.frequency, threshold.displacement
    assert f.tolist() == [10.0, 20.0, 40.0, 80.0, 160.0, 320.0, 500.0]  # the paper's test frequencies
    for frequency, microns in REPORTED_DISPLACEMENT.items():
        assert x[f == frequency][0] == pytest.approx(microns * 1e-6, rel=1e-12)
    # 160 Hz: the reported mean slope from 10 Hz, to the table's 3 digits
    slope = 20.0 * np.log10(x[f == 160.0][0] / x[f == 10.0][0]) / np.log2(160.0 / 10.0)
    assert slope == pytest.approx(MEAN_SLOPE, abs=0.01)
    assert np.isnan(x[f == 40.0][0]) and np.isnan(x[f == 80.0][0]) and np.isnan(x[f == 500.0][0])  # not reported


def test_the_table_holds_the_reported_impedance(threshold):
    f = threshold.frequency
    level = 20.0 * np.log10(threshold.impedance / 1e3)  # [N s/m] -> [dB re 1 N s/mm]
    assert np.all((level[f <= 40.0] >= IMPEDANCE_DB[0]) & (level[f <= 40.0] <= IMPEDANCE_DB[1]))
    for lo, hi, slope in SLOPES:
        measured = (level[f == hi][0] - level[f == lo][0]) / np.log2(hi / lo)
        assert measured == pytest.approx(slope, abs=0.02), (lo, hi)


def test_force_is_impedance_times_velocity_by_hand():
    # 26 um at 10 Hz through -37 dB re 1 N s/mm (14.13 N s/m): 14.13 x 2 pi 10 x 26e-6 = 0.02308 N
    assert force_from_displacement(10.0, 26e-6, 10 ** (-37 / 20) * 1e3) == pytest.approx(0.023076, rel=1e-4)
    assert force_from_displacement(320.0, 0.06e-6, 1.0) == pytest.approx(2 * np.pi * 320 * 0.06e-6, rel=1e-12)


def test_the_force_threshold_is_u_shaped_with_its_minimum_near_160_hz(threshold):
    """The source gives the force threshold only as a graph: U-shaped, lowest near 160 Hz; the
    product of its displacement threshold and impedance must have that shape."""
    f, force = threshold.frequency, threshold.force
    assert f[np.argmin(force)] == 160.0
    assert np.all(np.diff(force[f <= 160.0]) < 0) and np.all(np.diff(force[f >= 160.0]) > 0)
    assert force[0] == pytest.approx(0.0231, rel=2e-3)  # 10 Hz, by hand above
    assert 5e-5 < force.min() < 1e-4  # [N]: ~ -84 dB re 1 N


def test_interpolation_is_log_log_and_held_outside(threshold):
    f, force = threshold.frequency, threshold.force
    np.testing.assert_allclose(threshold.at(f), force, rtol=1e-12)
    mid = np.sqrt(80.0 * 160.0)  # geometric middle: the geometric mean of the two thresholds
    assert threshold.at(mid) == pytest.approx(np.sqrt(force[3] * force[4]), rel=1e-12)
    assert threshold.at(5.0) == pytest.approx(force[0], rel=1e-14)
    assert threshold.at(1000.0) == pytest.approx(force[-1], rel=1e-14)
    assert threshold.at(np.array([[30.0, 100.0]])).shape == (1, 2)
    with pytest.raises(ValueError):
        threshold.force[0] = 1.0  # read-only


def test_the_500_hz_force_is_a_lower_bound_from_the_held_minimum(threshold):
    """The displacement threshold is not reported at 500 Hz: held at the 320 Hz minimum, so the
    force there (and above, where it is held) underestimates the true threshold."""
    f = threshold.frequency
    expected = force_from_displacement(500.0, 0.06e-6, threshold.impedance[f == 500.0][0])
    assert threshold.force[-1] == pytest.approx(expected, rel=1e-12)
    assert "Israr" in threshold.describe() and "10-500 Hz" in threshold.describe()


def test_the_hand_impedance_of_a_mass_spring_damper_against_its_closed_forms(threshold):
    """|j w m + b + k / (j w)|: b at the resonance w0 = sqrt(k / m), w m well above it, k / w well
    below it; and the force threshold through it is the displacement threshold's velocity times
    it (the pen hold's own impedance gives the table's force back)."""
    from haptic_pin.perception import hand_impedance

    m, k, b = 0.2, 300.0, 4.0
    f0 = np.sqrt(k / m) / (2 * np.pi)
    assert hand_impedance(f0, m, k, b) == pytest.approx(b, rel=1e-12)
    assert hand_impedance(1e4, m, k, b) == pytest.approx(2 * np.pi * 1e4 * m, rel=1e-6)
    assert hand_impedance(1e-3, m, k, b) == pytest.approx(k / (2 * np.pi * 1e-3), rel=1e-6)
    f = threshold.frequency
    np.testing.assert_allclose(force_from_displacement(f, threshold.displacement_at(f), threshold.impedance),
                               threshold.force, rtol=1e-12)
    assert hand_impedance(160.0, m, k, b) / threshold.impedance[f == 160.0][0] == pytest.approx(200.8, rel=1e-3)
