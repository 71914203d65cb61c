import numpy as np
from scipy.spatial.transform import Rotation

from vehnav import frames


def test_velocity_acceleration_rate_are_derivatives(paper_start):
    """v = dr/dt, a = dv/dt and w_eb_b from dR/dt, by central differences on the truth."""
    tr = paper_start.trajectory
    t = np.linspace(100.0, 140.0, 23)
    h = 1e-3
    k, kp, km = tr.kinematics(t), tr.kinematics(t + h), tr.kinematics(t - h)
    v_fd = (kp.r_e - km.r_e) / (2 * h)
    a_fd = (kp.v_e - km.v_e) / (2 * h)
    assert np.abs(v_fd - k.v_e).max() < 1e-5
    assert np.abs(a_fd - k.a_e).max() < 1e-4
    # R(t+h) = R(t-h) exp([w] 2h) approximately (w in b)
    dR = np.einsum("nji,njk->nik", km.R_e_b, kp.R_e_b)
    w_fd = Rotation.from_matrix(dR).as_rotvec() / (2 * h)
    assert np.abs(w_fd - k.w_eb_b).max() < 1e-6
    assert np.abs(k.w_eb_b).max() > 0.1          # it really turns here


def test_static_prefix_is_exactly_at_rest(paper_start):
    tr = paper_start.trajectory
    t = np.linspace(0.0, 90.0, 50)
    k = tr.kinematics(t)
    assert np.all(k.v_e == 0.0) and np.all(k.a_e == 0.0) and np.all(k.w_eb_b == 0.0)
    assert np.all(k.r_e == k.r_e[0])
    # on the road near Calgary, the roof IMU about 1.8 m above the road at 1100 m
    llh = frames.ecef_to_llh(k.r_e[0])
    assert abs(np.degrees(llh[0]) - 51.08) < 1e-3 and abs(np.degrees(llh[1]) + 114.13) < 1e-3
    assert 1101.0 < llh[2] < 1103.0
    # rough parking spot: the vehicle is pitched and rolled
    rpa = frames.rpa_from_R_e_b(k.R_e_b[0], k.r_e[0])
    assert abs(np.degrees(rpa[0])) > 1.0 and abs(np.degrees(rpa[1])) > 0.5
    assert abs(np.degrees(rpa[2]) - 140.0) < 5.0     # facing south-east (the launch turns south-west)


def test_side_slip_peaks_in_the_four_outages(paper_built):
    """The paper's four situations: peak |beta_r| ~20, ~7, < 1, < 2 deg (while moving)."""
    from vehnav.sim.vehicle_sensors import side_slip

    b = paper_built
    assert len(b.outages_rel_s) == 4
    assert 15 * 60 <= b.dyn.t_s[-1] <= 30 * 60
    t = np.arange(0.0, b.dyn.t_s[-1], 0.01)
    ss = side_slip(b, t)
    beta = np.degrees(np.abs(ss["rear"]))
    peaks = []
    for (t0, t1, label) in b.outages_rel_s:
        assert abs(t1 - t0 - 40.0) < 1e-9
        m = (t >= t0) & (t <= t1) & (ss["speed_mps"] > 1.0)
        peaks.append(beta[m].max())
        print(f"outage {label!r} [{t0:.0f}, {t1:.0f}] s: peak rear side slip {peaks[-1]:.2f} deg")
    assert 18.0 <= peaks[0] <= 23.0
    assert 5.5 <= peaks[1] <= 8.5
    assert peaks[2] < 1.0
    assert peaks[3] < 2.0
    # physics, not paint: no axle ever transmits more than the road allows; in outage 1 the
    # driver demands more than the grip (wheels spin) and the car lags its speed schedule
    d = b.dyn
    assert d.traction_use.max() <= 0.95 + 1e-12
    o1 = (d.t_s >= b.outages_rel_s[0][0]) & (d.t_s <= b.outages_rel_s[0][1])
    assert d.demand_use[o1].max() > 1.5 and d.lag_distance_m[-1] > 1.0
    assert d.demand_use[~o1].max() < 0.9          # elsewhere the schedule is followed exactly
    # the first outage starts at rest: the vehicle moves off inside the window
    t0 = b.outages_rel_s[0][0]
    assert ss["speed_mps"][np.searchsorted(t, t0)] == 0.0


def test_a_drive_cut_inside_the_static_start_is_at_rest():
    from vehnav.sim.library import paper_scenario
    from vehnav.sim.scenario import build

    b = build(paper_scenario(), duration_s=30.0)
    k = b.trajectory.kinematics(np.linspace(0.0, 30.0, 7))
    assert np.all(k.v_e == 0.0) and np.all(k.w_eb_b == 0.0) and np.all(k.r_e == k.r_e[0])
    assert b.outages_rel_s == []
