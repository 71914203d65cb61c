import numpy as np
from scipy.spatial.transform import Rotation

from vehnav import frames
from vehnav.config import paper_config
from vehnav.sim.imu import gauss_markov, ideal_imu, imu_errors

from . import strapdown_ref


def test_stationary_imu_senses_gravity_and_earth_rate(paper_start):
    tr = paper_start.trajectory
    t = np.arange(1, 101) * 0.01
    f, w = ideal_imu(tr, t, 0.01)
    r = tr.kinematics(t[:1]).r_e[0]
    llh = frames.ecef_to_llh(r)
    g = frames.normal_gravity_magnitude(llh[0], llh[2])
    assert np.abs(np.linalg.norm(f, axis=1) - g).max() < 1e-9
    assert np.abs(np.linalg.norm(w, axis=1) - 7.292115e-5).max() < 1e-9
    # and the tilt is sensed: f has horizontal components in the rolled/pitched b frame
    assert np.abs(f[0, :2]).max() > 0.1


def test_zero_noise_imu_reproduces_truth_over_60_s(paper_start):
    """Integrating the error-free IMU (100 Hz averages) from the true state at t = 85 s over
    the 60 s of the outage-1 launch (standstill -> 20 deg side slip): < 5 mm, < 10 urad."""
    tr = paper_start.trajectory
    dt = 0.01
    t = 85.0 + np.arange(6001) * dt
    f, w = ideal_imu(tr, t[1:], dt)
    k = tr.kinematics(t)
    r, v, R = strapdown_ref.integrate(t, f, w, k.r_e[0], k.v_e[0], k.R_e_b[0])
    dr = np.linalg.norm(r - k.r_e, axis=1)
    da = np.linalg.norm(Rotation.from_matrix(np.einsum("nji,njk->nik", k.R_e_b, R)).as_rotvec(), axis=1)
    print(f"self-consistency over 60 s: max position error {dr.max():.3e} m, attitude {da.max():.3e} rad")
    assert np.linalg.norm(k.r_e[-1] - k.r_e[0]) > 200.0      # it really drove
    assert dr.max() < 5e-3
    assert da.max() < 10e-6


def test_imu_error_processes_match_the_spec():
    spec = paper_config().imu
    rng = np.random.default_rng(7)
    n = 200_000
    err, wa, wg = imu_errors(rng, spec, n)
    dt = 1.0 / spec.rate_hz
    # white noise per averaged sample = root PSD / sqrt(dt)
    assert abs(wa.std() / (spec.acc_vrw_mps_per_sqrt_s / np.sqrt(dt)) - 1.0) < 0.01
    assert abs(wg.std() / (spec.gyro_arw_rad_per_sqrt_s / np.sqrt(dt)) - 1.0) < 0.01
    # Gauss-Markov: lag-one correlation exp(-dt/tau) (checked on many short, fast processes)
    x = gauss_markov(np.random.default_rng(3), 5000, 400, 1.0, 2.0, 10.0)
    assert abs(x.std() / 2.0 - 1.0) < 0.02
    rho = np.mean(x[1:] * x[:-1]) / np.mean(x * x)
    assert abs(rho - np.exp(-0.1)) < 0.005
