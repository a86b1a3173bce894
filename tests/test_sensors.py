"""Sensors against the laws they claim: the gyro's white noise has the standard deviation and
the one-sided PSD its density implies at the sample rate, the bias random walk's variance
grows as K^2 t, the delay hands over the measurement of d samples before, draws are
reproducible per (seed, run) and independent of the run's own draws."""

import math

import numpy as np
import pytest
import scipy.signal

from mjftc.model.sensors import Sensors, SensorStream, imu_noise, sensor_rng

DEG = math.pi / 180.0


@pytest.mark.parametrize("rate", [250.0, 500.0, 1000.0])
def test_gyro_white_noise_std_and_one_sided_psd(rate):
    """sigma = N sqrt(f_s / 2) (one-sided density N, bandwidth f_s / 2): with 2e5 samples
    per axis the sample std is within 1.5 % (about 9 of its standard errors, 0.16 %; false
    alarm < 1e-15); the Welch one-sided PSD (scipy's default) averages N^2 within 5 %
    (about 8 of its standard errors: 1024 segments of 512)."""
    N = 0.014
    sens = Sensors(model="imu", gyro_noise_density=N, gyro_bias_walk=0.0, attitude_noise=0.0)
    nz = imu_noise(sens, sensor_rng(7, 0), 1.0 / rate, 200_000 - 1)
    want = N * DEG * math.sqrt(rate / 2.0)
    std = nz.gyro_white.std(axis=0, ddof=1)
    np.testing.assert_allclose(std, want, rtol=0.015)
    f, P = scipy.signal.welch(nz.gyro_white[:, 0], fs=rate, nperseg=512)
    assert np.mean(P[1:-1]) == pytest.approx((N * DEG) ** 2, rel=0.05)
    assert np.all(nz.gyro_bias == 0) and np.all(nz.attitude == 0)


def test_bias_random_walk_variance_linear_in_time():
    """Var b(t) = K^2 t over 4000 runs at five times (each within 12 %: the estimator's
    relative standard error is sqrt(2 / 3999) = 2.2 %, so 5.4 sigma; false alarm about 1e-7
    for the five) and b(0) = 0."""
    K, Ts, n = 0.5, 1e-3, 4000
    sens = Sensors(model="imu", gyro_noise_density=0.0, gyro_bias_walk=K, attitude_noise=0.0)
    B = np.stack([imu_noise(sens, sensor_rng(3, q), Ts, 1000).gyro_bias for q in range(n)])
    assert np.all(B[:, 0] == 0)
    for k in (50, 200, 400, 700, 1000):
        var = B[:, k].var(axis=0, ddof=1)
        np.testing.assert_allclose(var, (K * DEG) ** 2 * k * Ts, rtol=0.12)


def test_attitude_noise_std():
    sens = Sensors(model="imu", gyro_noise_density=0.0, gyro_bias_walk=0.0, attitude_noise=0.3)
    nz = imu_noise(sens, sensor_rng(1, 2), 1e-3, 100_000 - 1)
    np.testing.assert_allclose(nz.attitude.std(axis=0, ddof=1), 0.3 * DEG, rtol=0.015)


def test_draws_reproducible_per_run_and_documented_order():
    sens = Sensors(model="imu")
    a = imu_noise(sens, sensor_rng(5, 3), 1e-3, 99)
    b = imu_noise(sens, sensor_rng(5, 3), 1e-3, 99)
    c = imu_noise(sens, sensor_rng(5, 4), 1e-3, 99)
    np.testing.assert_array_equal(a.gyro_white, b.gyro_white)
    assert not np.allclose(a.gyro_white, c.gyro_white)
    # the order: per sample, 3 gyro normals, 3 bias steps, 3 attitude normals, from the
    # counter-based stream written out here from its definition (sensors.py docstring)
    z = _counter_normals_by_hand(5, 3, 100)
    sigma_g = sens.gyro_noise_density * DEG * math.sqrt(0.5 / 1e-3)
    np.testing.assert_allclose(a.gyro_white, sigma_g * z[:, 0:3], rtol=1e-12)
    np.testing.assert_allclose(a.attitude, sens.attitude_noise * DEG * z[:, 6:9], rtol=1e-12)
    step = sens.gyro_bias_walk * DEG * math.sqrt(1e-3)
    np.testing.assert_allclose(a.gyro_bias[1:], np.cumsum(step * z[:-1, 3:6], axis=0),
                               rtol=1e-9)
    # independent of the run's own generator, run_rng = SeedSequence(seed, spawn_key=(run,))
    from mjftc.model.markov import run_rng

    assert not np.allclose(run_rng(5, 3).standard_normal(9), z[0])


def _counter_normals_by_hand(seed, run, samples):
    """The documented stream with Python integers (mod 2^64) and math's functions."""
    G, MASK = 0x9E3779B97F4A7C15, 2**64 - 1

    def mix(v):
        v = ((v ^ (v >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        v = ((v ^ (v >> 27)) * 0x94D049BB133111EB) & MASK
        return v ^ (v >> 31)

    key = mix((mix((seed + G) & MASK) + (run + 1) * G) & MASK)

    def unif(i):
        return ((mix((key + (i + 1) * G) & MASK) >> 11) + 0.5) * 2.0 ** -53

    out = np.empty((samples, 9))
    for k in range(samples):
        for j in range(9):
            c = 5 * k + j // 2
            rad = math.sqrt(-2.0 * math.log(unif(2 * c)))
            ang = 2.0 * math.pi * unif(2 * c + 1)
            out[k, j] = rad * (math.cos(ang) if j % 2 == 0 else math.sin(ang))
    return out


def test_delay_hands_over_the_measurement_d_samples_before():
    sens = Sensors(model="ideal", delay_samples=3)
    st = SensorStream(sens, None, 1, 0, 1e-3, 20)
    seen = [st.seen(k, [float(k), -float(k)])[0] for k in range(10)]
    assert seen == [0, 0, 0, 0, 1, 2, 3, 4, 5, 6]
    assert not st.ideal and SensorStream(Sensors(), None, 1, 0, 1e-3, 20).ideal
