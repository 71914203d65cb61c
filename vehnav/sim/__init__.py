"""vehnav.sim: the simulator. A scripted drive through vehicle dynamics with tyre slip, a
smooth WGS84 truth of the IMU, and every sensor synthesized from that one truth, written
as a drive directory (the README's format) with ``truth.csv`` and ``truth.toml``.

Public API
----------
``simulate.simulate(out_dir, scenario="paper", seed=0, duration_s=None, gnss=True, zero_noise=False) -> SimResult``
    the whole drive directory; ``simulate.simulate_paper(out_dir, seed, duration_s) -> Path``.
``library.SCENARIOS``                       built-ins: paper, straight, circle, figure_eight, stop_and_go.
``scenario.Scenario / Phase / build(sc, duration_s=None) -> BuiltScenario``; ``scenario_from_toml(path)``.
``dynamics.VehicleParams / integrate``      bicycle model, Pacejka tyres, friction ellipse, suspension.
``trajectory.Trajectory``                   quintic-spline truth: ``kinematics(t) -> Kinematics``
                                            (r_e, v_e, a_e, R_e_b, w_eb_b); ``specific_force_b``,
                                            ``angular_rate_ib_b``, ``point_kinematics``.
``imu.ideal_imu(traj, t, dt)``              exact interval averages; ``imu_errors``, ``corrupt``, ``gauss_markov``.
``slip_truth.closed_form / drive_fit``      the slip compliances the tyre model implies (truth.toml [wheels]).
``vehicle_sensors.wheel_speeds / glyrs / side_slip``  WSS (eq (9) inputs), GL1/GL2/YRS (eqs (2)(4)), beta_r (eq (11)).
``gnss_obs.simulate_receiver``              L1/L2 phase, C1/P1/P2, D1/D2 from the broadcast ephemeris.
``vehnav.io.rinex_write.write_obs``         RINEX 2.11 observation writer.
``cli.add_arguments / run``                 ``vehnav simulate OUT --scenario paper --seed N [--duration-s] [--plot]``.
``plot.plot_drive(drive, png)``             track with outage windows and side slip vs time.
``car_drive.make_drive(seed, duration_s, ...)``  a small analytic car-like `Drive` + DD epochs in memory
                                            (the tests' and ``benchmarks/ekf_speed.py``'s drive).
"""
