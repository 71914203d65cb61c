"""`vehnav.factors.vehicle_block.VehicleBlock` and `vehnav.factors.gnss_dd_block.DDBlock`:
the vectorized vehicle and DD factors equal the CustomFactors they replace (linear
factors, error, batch optimum) on a short simulated drive with standstill, pull-away and
cruise, strategies 1-4."""

import gtsam
import numpy as np
import pytest

from vehnav.graph import batch
from vehnav.factors import keys as K


@pytest.fixture(scope="module")
def drive_setup(tmp_path_factory):
    """A 70-s straight drive (20 s standstill, pull-away, cruise), its DD epochs and the
    initial states of 1-Hz nodes (as `vehnav.graph.smoother.solve_batch`)."""
    from vehnav.factors.imu import ImuData
    from vehnav.graph.smoother import prepare
    from vehnav.graph.initial import initial_states
    from vehnav.io.drive_dir import read_drive
    from vehnav.sim.simulate import simulate

    out = tmp_path_factory.mktemp("straight")
    simulate(out, "straight", seed=2, duration_s=70.0)
    drive = read_drive(out, with_truth=False)
    cfg = drive.config
    epochs, fix_t, fix_r, base_e, _, _ = prepare(drive, estimate_iono=False)
    imu = ImuData(drive.imu.t_gps_s, drive.imu.gyro_radps, drive.imu.acc_mps2, cfg.imu)
    ep_t = np.array([ep.t_gps_s for ep in epochs])
    t0, t1 = ep_t[ep_t >= imu.t[1]][0], min(ep_t[-1], imu.t[-1])
    tn = t0 + np.arange(int(np.floor(t1 - t0 + 1e-9)) + 1)
    tn = imu.t[np.clip(np.searchsorted(imu.t, tn - 1e-7), 0, imu.t.size - 1)]
    by_t = {round(ep.t_gps_s, 3): ep for ep in epochs}
    Ts, vs = initial_states(tn, fix_t, fix_r, imu, np.asarray(cfg.gnss.antenna_lever_b_m, float))
    return drive, imu, base_e, tn, Ts, vs, [by_t.get(round(float(t), 3)) for t in tn]


_GNSS_INS = {}


def _graph(drive_setup, strategy, **vehicle_options):
    """Builder with the vehicle factors added about the GNSS/INS solution (solve_drive's stage 2)."""
    from vehnav.graph.builder import BuildOptions, GraphBuilder
    from vehnav.graph.vehicle import VehicleFactors, VehicleOptions
    from vehnav.options import BatchOptions

    drive, imu, base_e, tn, Ts, vs, eps = drive_setup
    b = GraphBuilder(drive.config, imu, base_e, BuildOptions(strategy=strategy, use_doppler=BatchOptions().use_doppler))
    b.add_nodes(tn, Ts, vs, eps)
    if strategy not in _GNSS_INS:
        _GNSS_INS[strategy] = batch.optimize(b.graph, b.initial, batch.LMParams(max_iterations=20)).values
    vf = VehicleFactors(b, drive, VehicleOptions(**vehicle_options))
    vf.add_all(_GNSS_INS[strategy])
    b.vehicle_factors = vf
    return b, vf, gtsam.Values(_GNSS_INS[strategy])


def _perturbed(values, seed):
    """A seeded random state near ``values`` (attitudes, velocities, biases, calibration)."""
    rng = np.random.default_rng(seed)
    out = gtsam.Values(values)
    for key in values.keys():
        c = chr(gtsam.Symbol(key).chr())
        if c == "x":
            T = values.atPose3(key)
            out.update(key, gtsam.Pose3(T.rotation().compose(gtsam.Rot3.Expmap(rng.normal(0, 0.01, 3))),
                                        T.translation() + rng.normal(0, 0.5, 3)))
        elif c == "v":
            out.update(key, values.atVector(key) + rng.normal(0, 0.3, 3))
        elif c == "g":
            out.update(key, values.atVector(key) + rng.normal(0, [0.02, 0.02, 0.002]))
    if values.exists(K.S):
        out.update(K.S, values.atDouble(K.S) + 0.01)
        out.update(K.M_BV, values.atVector(K.M_BV) + rng.normal(0, 0.02, 3))
        out.update(K.M_BGY, values.atVector(K.M_BGY) + rng.normal(0, 0.02, 3))
    return out


def _linear_differences(b, blk, values):
    """(max |A_block - A_custom| / max(1, |A_custom|), max |b_block - b_custom|) over the
    block's factors (whitened), keys compared in order."""
    worst_A = worst_b = 0.0
    for i, lf in zip(blk.indices, blk.linearize(values)):
        ref = b.graph.at(i).linearize(values)
        assert list(lf.keys()) == list(ref.keys())
        A1, b1 = lf.jacobian()
        A0, b0 = ref.jacobian()
        worst_A = max(worst_A, np.max(np.abs(A1 - A0)) / max(1.0, np.max(np.abs(A0))))
        worst_b = max(worst_b, np.max(np.abs(b1 - b0)))
    return worst_A, worst_b


def _worst_linear_difference(b, blk, values):
    return max(_linear_differences(b, blk, values))


CASES = [
    (2, {}, {"wss", "zupt", "glyrs"}),
    (3, {"case2_hold_bv_heading": True}, {"wss_gy", "zupt", "glyrs"}),
    (3, {"case2_hold_bv_heading": False}, {"wss_gy", "zupt", "glyrs"}),
    (4, {}, {"wss_gy", "zupt", "glyrs"}),
    (4, {"min_speed_mps": 4.0}, {"wss_gy", "zupt", "glyrs"}),      # more nodes on eq (11)'s slow fallback
]


@pytest.mark.parametrize("strategy,opts,kinds", CASES)
def test_block_linearization_and_error_equal_the_custom_factors(drive_setup, strategy, opts, kinds):
    b, vf, values = _graph(drive_setup, strategy, **opts)
    assert {spec.kind for spec, _ in vf.specs.values()} == kinds
    blk = vf.block()
    assert blk.indices == sorted(vf.specs)
    if strategy == 4:
        # the slow fallback (beta_r = 0) is taken at some moving nodes, eq (11) at others
        iv = vf.glyrs_info
        slow = [k for k in vf.wss_index if k in iv and vf._v_wss(vf.b.t_nodes[k]) > 0
                and abs(iv[k][0].prop.V_hat[1]) < vf.opt.min_speed_mps]
        assert len(slow) >= 1
    for seed in (None, 1, 2):
        vals = values if seed is None else _perturbed(values, seed)
        d = _worst_linear_difference(b, blk, vals)
        e_ref = sum(b.graph.at(i).error(vals) for i in blk.indices)
        e_blk = blk.error(vals)
        print(f"\nS{strategy} {opts} seed {seed}: worst A/b difference {d:.1e}, F {e_blk:.6e} vs {e_ref:.6e}")
        assert d < 1e-9
        assert abs(e_blk - e_ref) <= 1e-10 * max(1.0, e_ref)


@pytest.mark.parametrize("strategy,iono", [(1, False), (4, False), (1, True)])
def test_dd_block_linearization_and_error_equal_the_custom_factors(drive_setup, strategy, iono):
    """The DD epoch block: A equal to rounding, b (whitened) to 1e-8: the residuals are
    differences of ~2e7 m ranges, whose last bits (4e-9 m) depend on the order of the
    sums; the whitened scale is 1 / (3 mm). ``iono``: with the residual ionosphere's
    columns (`vehnav.graph.builder.BuildOptions.estimate_iono`), ``IONO`` perturbed too."""
    from vehnav.factors.gnss_dd_block import DDBlock

    b, vf, values = _graph(drive_setup, strategy) if strategy > 1 else _graph_gnss(drive_setup, iono)
    assert values.exists(K.IONO) == iono
    blk = DDBlock([(i, m, f) for i, (m, f) in sorted(b.dd_models.items())])
    assert len(blk.indices) > 30 and blk.indices == sorted(b.dd_models)
    for seed in (None, 1, 2):
        vals = values if seed is None else _perturbed(values, seed)
        if iono and seed is not None:
            vals.update(K.IONO, np.random.default_rng(seed).normal(0, [2.0, 1.0, 1.0]))
        dA, db = _linear_differences(b, blk, vals)
        e_ref = sum(b.graph.at(i).error(vals) for i in blk.indices)
        e_blk = blk.error(vals)
        print(f"\nDD S{strategy} seed {seed}: A {dA:.1e}, b {db:.1e}, F {e_blk:.9e} vs {e_ref:.9e}")
        assert dA < 1e-9 and db < 1e-8
        assert abs(e_blk - e_ref) <= 1e-10 * max(1.0, e_ref)


def _graph_gnss(drive_setup, estimate_iono=False):
    from vehnav.graph.builder import BuildOptions, GraphBuilder

    drive, imu, base_e, tn, Ts, vs, eps = drive_setup
    b = GraphBuilder(drive.config, imu, base_e, BuildOptions(strategy=1, estimate_iono=estimate_iono))
    b.add_nodes(tn, Ts, vs, eps)
    return b, None, gtsam.Values(b.initial)


def test_block_refuses_stale_use(drive_setup):
    """A replay factor linearized outside prepare()/release() raises (no stale answers)."""
    b, vf, values = _graph(drive_setup, 4)
    blk = vf.block()
    i = blk.indices[0]
    with pytest.raises(RuntimeError):
        blk.replacements()[i].linearize(values)


def test_case2_standstill_uses_the_zero_velocity_factor(drive_setup):
    """Cases I, II and III alike: a node with both rear wheels at 0 has the zero-velocity
    factor on X(k), V(k) only."""
    for strategy in (2, 3, 4):
        b, vf, _ = _graph(drive_setup, strategy)
        for k, idx in vf.wss_index.items():
            spec = vf.specs[idx][0]
            assert (spec.kind == "zupt") == (vf._v_wss(vf.b.t_nodes[k]) == 0.0)
            if spec.kind == "zupt":
                assert list(b.graph.at(idx).keys()) == [K.X(k), K.V(k)]


def _hessian_diagonal_by_factor(linear, keys_dims):
    """Reference for `batch._hessian_diagonal`: ``A^T A``'s diagonal factor by factor."""
    out = {key: np.zeros(dim) for key, dim in keys_dims}
    for i in range(linear.size()):
        f = linear.at(i)
        if f is None:
            continue
        A, _ = f.jacobian()
        col = 0
        for key in f.keys():
            dim = out[key].size
            out[key] += np.sum(A[:, col:col + dim] ** 2, axis=0)
            col += dim
    return out


def _max_difference(v1, v0):
    dp = dr = 0.0
    for key in v0.keys():
        c = chr(gtsam.Symbol(key).chr())
        if c == "x":
            T0, T1 = v0.atPose3(key), v1.atPose3(key)
            dp = max(dp, float(np.max(np.abs(T1.translation() - T0.translation()))))
            dr = max(dr, float(np.max(np.abs(T0.rotation().logmap(T1.rotation())))))
    return dp, dr


@pytest.mark.parametrize("strategy", [3, 4])
def test_batch_solve_with_blocks_equals_without(drive_setup, strategy):
    """LM with the vectorized blocks (vehicle and DD) follows LM with the CustomFactors:
    after two iterations the iterates agree to a few ulps of the ECEF coordinates (1.4e-9 m
    each), and both converge to the same optimum; then with a refresh of the GL/YRS
    expansions and WSS noise models (blocks rebuilt). The 70-s float graph has a nearly
    undetermined SD ambiguity (the undamped system is indeterminate at it), along which
    LM stops wherever its path ends (positions 4e-5 m apart): a 1-cycle prior on every
    ambiguity, in both solves, makes the optimum unique."""
    b, vf, values = _graph(drive_setup, strategy)
    for key in b.amb.value:
        b.graph.add(gtsam.PriorFactorDouble(key, values.atDouble(key), gtsam.noiseModel.Isotropic.Sigma(1, 1.0)))
    blocks = batch.factor_blocks(b)
    assert len(blocks) == 2                                   # vehicle and DD
    p2 = batch.LMParams(max_iterations=2, accel_depth=0)
    ref = batch.optimize(b.graph, values, p2)
    vec = batch.optimize(b.graph, values, p2, blocks=blocks)
    dp, dr = _max_difference(vec.values, ref.values)
    print(f"\nS{strategy}, 2 iterations: max |dp| {dp:.1e} m, |drot| {dr:.1e} rad")
    assert dp < 1e-7 and dr < 1e-9
    p = batch.LMParams(max_iterations=100, relative_error_tol=1e-12)
    ref = batch.optimize(b.graph, values, p)
    vec = batch.optimize(b.graph, values, p, blocks=blocks)
    dp, dr = _max_difference(vec.values, ref.values)
    print(f"S{strategy}, converged: F {vec.error:.9e} vs {ref.error:.9e}; max |dp| {dp:.1e} m, |drot| {dr:.1e} rad; "
          f"{vec.linearizations} vs {ref.linearizations} linearizations")
    assert dp < 1e-6 and dr < 1e-8
    assert abs(vec.error - ref.error) <= 1e-8 * ref.error
    # the final linearization (marginals, LAMBDA) includes the block: the same system
    p0 = batch.LMParams(max_iterations=0)
    lin_ref = batch.optimize(b.graph, ref.values, p0).linear
    lin_vec = batch.optimize(b.graph, ref.values, p0, blocks=blocks).linear
    # (each node's GL/YRS and WSS rows are one merged factor: fewer factors, the same rows)
    n_merged = sum(f is None for blk in blocks for f in blk.solve_replacements().values())
    assert n_merged > 0 and lin_vec.size() == lin_ref.size() - n_merged
    H_ref, H_vec = lin_ref.augmentedHessian(), lin_vec.augmentedHessian()
    assert np.max(np.abs(H_vec - H_ref)) <= 1e-9 * np.max(np.abs(H_ref))
    # refresh about the solution (new expansions and noise models): rebuilt block, same again
    vf.refresh_wss(ref.values)
    blk = vf.block()
    assert _worst_linear_difference(b, blk, _perturbed(ref.values, 3)) < 1e-9
    ref2 = batch.optimize(b.graph, ref.values, p2)
    vec2 = batch.optimize(b.graph, ref.values, p2, blocks=batch.factor_blocks(b))
    dp, dr = _max_difference(vec2.values, ref2.values)
    # From the optimum the steps are small (S3: 1.3e-5 m, 8.2e-7 rad) and the S3 system is
    # ill-conditioned along the weak ambiguity: the two solves agree to 0.4 % of the step
    # (S4 < 0.01 %), while the stale block (not rebuilt) takes no step at all (100 %). The
    # absolute bounds of the first comparison held on one CPU only: numpy's SIMD exp / sin
    # differ by an ulp between CPUs, and this solve amplifies it.
    sp, sr = _max_difference(ref2.values, ref.values)
    assert sp > 1e-6 and sr > 1e-7
    assert dp <= 0.02 * sp and dr <= 0.02 * sr


def test_batched_propagation_equals_the_models_per_interval():
    """`vehnav.factors.glyrs_batch.propagate_grouped` = `vehnav.models.glyrs.propagate_velocity_gy`
    (trapezoid, vertical hold, Jacobians) interval by interval, to 1e-12."""
    from vehnav.factors.glyrs_batch import propagate_grouped
    from vehnav.models import glyrs as mgl

    rng = np.random.default_rng(5)
    m = 40
    ns = rng.choice([1, 19, 20, 21], m)
    V0 = rng.normal(0, 10, (m, 3))
    b, d, g = rng.normal(0, 0.1, (m, 2)), rng.normal(0, 0.01, m), rng.normal(0, 0.3, (m, 3))
    dt = rng.uniform(0.9, 1.1, m)
    fl = [rng.normal(0, 2, (n, 3)) for n in ns]
    gl = [rng.normal(0, 0.3, n) for n in ns]
    out = propagate_grouped(V0, fl, gl, b, d, g, dt)
    for i in range(m):
        V, J = mgl.propagate_velocity_gy(V0[i], fl[i], gl[i], b[i], d[i], g[i], dt[i], "trapezoid", "hold",
                                         jacobians=True)
        assert np.max(np.abs(V - out[i][0])) < 1e-12
        for name in ("V0_GY", "b_gl", "d_yaw", "g_gy"):
            assert np.max(np.abs(J[name] - out[i][1][name])) < 1e-12, name


@pytest.mark.parametrize("strategy", [3, 4])
def test_vehicle_factors_batched_build_and_refresh_equal_per_node(drive_setup, strategy):
    """`VehicleFactors.add_all` / ``refresh_wss`` (eq (16) expanded for all intervals at
    once) give the factors node-by-node `add` gives: same propagation, covariances and
    case II/III measurements, to 1e-12."""
    from vehnav.graph.builder import BuildOptions, GraphBuilder
    from vehnav.graph.vehicle import VehicleFactors, VehicleOptions
    from vehnav.options import BatchOptions

    b, vf, values = _graph(drive_setup, strategy)
    drive, imu, base_e, tn, Ts, vs, eps = drive_setup
    b2 = GraphBuilder(drive.config, imu, base_e, BuildOptions(strategy=strategy, use_doppler=BatchOptions().use_doppler))
    b2.add_nodes(tn, Ts, vs, eps)
    vf2 = VehicleFactors(b2, drive, VehicleOptions())
    for k in range(len(b2.t_nodes)):
        vf2.add(k, values)                       # the per-interval expansion

    def compare(vfa, vfb):
        assert sorted(vfa.specs) == sorted(vfb.specs)
        for idx in vfa.specs:
            sa, sb = vfa.specs[idx][0], vfb.specs[idx][0]
            assert sa.kind == sb.kind
            for name, va in sa.kwargs.items():
                vb = sb.kwargs[name]
                if name == "interval":
                    for attr in ("c", "JV", "Jbias", "JgH", "ge_i", "ge_j", "gyro_i", "gyro_j"):
                        assert np.max(np.abs(getattr(va, attr) - getattr(vb, attr))) < 1e-12, attr
                elif isinstance(va, (np.ndarray, float)) and not isinstance(va, bool):
                    assert np.max(np.abs(np.asarray(va) - np.asarray(vb))) < 1e-12, name
    compare(vf, vf2)
    moved = _perturbed(values, 11)
    vf.refresh_wss(moved)
    vf2._clear_expansions()
    for k, idx in vf2.glyrs_index.items():          # per-interval refresh
        spec, info = vf2._glyrs_factor(k, moved)
        vf2.glyrs_info[k] = info
        vf2.specs[idx] = (spec, spec.build())
    for k, idx in vf2.wss_index.items():
        spec = vf2._wss_factor(k, moved)
        if spec is not None:
            vf2.specs[idx] = (spec, spec.build())
    compare(vf, vf2)


@pytest.mark.parametrize("strategy", [1, 4])
def test_hessian_diagonal_from_sparse_jacobian_equals_factor_by_factor(drive_setup, strategy):
    """`batch._hessian_diagonal` (column sums of squares of GTSAM's sparse Jacobian) equals
    the per-factor reference, key by key, to 1e-12 relative (a key without a factor: zeros)."""
    b, vf, values = _graph(drive_setup, strategy) if strategy > 1 else (None, None, None)
    if b is None:
        from vehnav.graph.builder import BuildOptions, GraphBuilder

        drive, imu, base_e, tn, Ts, vs, eps = drive_setup
        b = GraphBuilder(drive.config, imu, base_e, BuildOptions(strategy=1))
        b.add_nodes(tn, Ts, vs, eps)
        values = b.initial
    values = gtsam.Values(values)
    values.insert(gtsam.symbol("z", 7), np.zeros(2))          # a variable no factor touches
    linear = b.graph.linearize(values)
    kd = batch._keys_dims(values)
    fast, ref = batch._hessian_diagonal(linear, kd), _hessian_diagonal_by_factor(linear, kd)
    assert sorted(fast) == sorted(ref)
    for key in ref:
        assert np.allclose(fast[key], ref[key], rtol=1e-12, atol=0.0), gtsam.DefaultKeyFormatter(key)
    assert np.all(fast[gtsam.symbol("z", 7)] == 0.0)


def _random_linear_graph(seed, n=60):
    """A random Gaussian graph shaped like the drive's: a chain of nodes (dims 6, 3, 1),
    drive-wide keys on every node's factor, "ambiguity" keys spanning random arcs."""
    rng = np.random.default_rng(seed)
    dims = {}
    node = [gtsam.symbol("x", k) for k in range(n)]
    for k in node:
        dims[k] = int(rng.choice([1, 3, 6]))
    glob = [gtsam.symbol("s", 0), gtsam.symbol("m", 0)]
    dims[glob[0]], dims[glob[1]] = 1, 3
    arcs = []
    for a in range(8):
        k0 = int(rng.integers(0, n - 5))
        arcs.append((gtsam.symbol("n", a), k0, int(rng.integers(k0 + 3, n))))
        dims[arcs[-1][0]] = 1
    unit = gtsam.noiseModel.Unit.Create
    g = gtsam.GaussianFactorGraph()

    def mat(rows, key):
        return rng.normal(0, 1, (rows, dims[key]))

    g.add(gtsam.JacobianFactor(node[0], mat(dims[node[0]], node[0]) + 3 * np.eye(dims[node[0]]),
                               rng.normal(size=dims[node[0]]), unit(dims[node[0]])))
    for k in range(n - 1):
        r = dims[node[k + 1]] + 2
        g.add(gtsam.JacobianFactor(node[k], mat(r, node[k]), node[k + 1], mat(r, node[k + 1]), glob[k % 2],
                                   mat(r, glob[k % 2]), rng.normal(size=r), unit(r)))
    for key, k0, k1 in arcs:
        for k in range(k0, k1 + 1):
            g.add(gtsam.JacobianFactor(node[k], mat(2, node[k]), key, mat(2, key), rng.normal(size=2), unit(2)))
    for key in glob:
        g.add(gtsam.JacobianFactor(key, np.eye(dims[key]), np.zeros(dims[key]), unit(dims[key])))
    return g, dims


def _dense_marginals(g, dims):
    keys = sorted(dims)
    ordering = gtsam.Ordering()
    for k in keys:
        ordering.push_back(k)
    H, _ = g.hessian(ordering)
    P = np.linalg.inv(H)
    off = np.cumsum([0] + [dims[k] for k in keys])
    return {k: P[off[i]:off[i + 1], off[i]:off[i + 1]] for i, k in enumerate(keys)}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_block_marginals_equal_the_dense_inverse(seed):
    """`vehnav.graph.bayes_tree_marginals.block_marginals` (one sweep over the Bayes tree)
    equals the blocks of the inverse of the dense information matrix, for every key, to
    1e-9 of the sigmas, and `gtsam.Marginals`' per-key answers (the reference it replaces)."""
    from vehnav.graph.bayes_tree_marginals import block_marginals

    g, dims = _random_linear_graph(seed)
    keys = sorted(dims)
    dense = _dense_marginals(g, dims)
    out = block_marginals(g, dims)
    values = gtsam.Values()
    for k in keys:
        values.insert(k, np.zeros(dims[k]))
    ref = gtsam.Marginals(g, values)
    assert sorted(out) == keys
    for k in keys:
        Pk = dense[k]
        s = np.sqrt(np.diag(Pk))
        assert np.max(np.abs(out[k] - Pk) / np.outer(s, s)) < 1e-9, gtsam.DefaultKeyFormatter(k)
        assert np.max(np.abs(out[k] - ref.marginalCovariance(k)) / np.outer(s, s)) < 1e-9
    mc = batch.MarginalCovariances(g, values)
    assert np.allclose(mc.sigma(keys[5]), np.sqrt(np.diag(dense[keys[5]])), rtol=1e-9, atol=0)


@pytest.mark.parametrize("corrupt_calls", [1, 2])
def test_block_marginals_repairs_a_sweep_that_lost_precision(monkeypatch, caplog, corrupt_calls):
    """A sweep whose deepest key is off by 1e-4 of its variance (drive 0708 with 45-s bias
    time constants lost every digit 900 cliques down a 1845-clique chain) is caught by the
    check at that key: repeated on the second tree when only the first sweep is wrong, every
    key from `gtsam.Marginals` when both are (a warning). Either way the result is the dense
    inverse's, and a negative variance anywhere fails the check as well."""
    import vehnav.graph.bayes_tree_marginals as BT

    g, dims = _random_linear_graph(2)
    dense = _dense_marginals(g, dims)
    sweep, calls = BT._sweep, []

    def corrupted(bt, d):
        out, deep = sweep(bt, d)
        calls.append(deep)
        if len(calls) <= corrupt_calls:
            out[deep] = out[deep] * (1.0 + 1e-4)
        return out, deep

    monkeypatch.setattr(BT, "_sweep", corrupted)
    with caplog.at_level("INFO", logger=BT.__name__):
        out = BT.block_marginals(g, dims)
    assert len(calls) == 2
    assert ("gtsam.Marginals" in caplog.text) == (corrupt_calls == 2)
    for k, P in dense.items():
        s = np.sqrt(np.diag(P))
        assert np.max(np.abs(out[k] - P) / np.outer(s, s)) < 1e-9, gtsam.DefaultKeyFormatter(k)
    monkeypatch.setattr(BT, "_sweep", sweep)
    good, deep = BT._sweep(BT._eliminate(g, None), dims)
    assert BT._check(g, dims, good, deep)[0]
    other = next(k for k in good if k != deep)
    good[other] = -good[other]
    assert not BT._check(g, dims, good, deep)[0]


def test_grouped_damping_equals_per_key_damping(drive_setup):
    """The grouped damping factors (`batch._damping_graph_grouped`) add the same ``lam I``
    as one prior per key: same Hessian and the same damped solution (1e-10); no group
    joins keys that share no factor."""
    b, vf, values = _graph(drive_setup, 4)
    kd = batch._keys_dims(values)
    groups = batch._damping_groups(b.graph, kd)
    assert sorted(k for g in groups for k, _ in g) == sorted(k for k, _ in kd)
    together = [set(b.graph.at(i).keys()) for i in range(b.graph.size())]
    for g in groups:
        assert len(g) <= 3 and any({k for k, _ in g} <= s for s in together)
    assert len(groups) < 0.6 * len(kd)
    lam = 0.37
    ordering = gtsam.Ordering()
    for k, _ in kd:
        ordering.push_back(k)
    Ha, ga = batch._damping_graph(kd, lam, None).hessian(ordering)
    Hb, gb = batch._damping_graph_grouped(groups, lam).hessian(ordering)
    assert np.array_equal(Ha, Hb) and np.array_equal(ga, gb)
    linear = b.graph.linearize(values)
    da, db = linear.clone(), linear.clone()
    da.push_back(batch._damping_graph(kd, lam, None))
    db.push_back(batch._damping_graph_grouped(groups, lam))
    xa, xb = da.optimize().vector(), db.optimize().vector()
    assert np.max(np.abs(xa - xb)) <= 1e-10 * max(1.0, np.max(np.abs(xa)))


def _reference_solution_arrays(t_nodes, values, m):
    """`solution_from_values`' per-node formulas, node by node (the reference)."""
    from vehnav import frames

    n = len(t_nodes)
    r, q, s_pos, s_vel, s_att, sb = (np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3)),
                                     np.empty((n, 3)), np.empty((n, 6)))
    for k in range(n):
        T = values.atPose3(K.X(k))
        R = T.rotation().matrix()
        r[k] = T.translation()
        q[k] = frames.quat_from_dcm(R)
        llh = frames.ecef_to_llh(r[k])
        Ren = frames.R_e_n(llh[0], llh[1])
        P = m.cov(K.X(k))
        s_pos[k] = np.sqrt(np.diag(Ren.T @ R @ P[3:, 3:] @ R.T @ Ren))
        s_vel[k] = np.sqrt(np.diag(Ren.T @ m.cov(K.V(k)) @ Ren))
        R_nb = Ren.T @ R
        Pa = R_nb @ P[:3, :3] @ R_nb.T
        xh, yh = np.r_[R_nb[:2, 0], 0.0], np.r_[R_nb[:2, 1], 0.0]
        xh /= np.linalg.norm(xh)
        yh /= np.linalg.norm(yh)
        s_att[k] = np.sqrt([yh @ Pa @ yh, xh @ Pa @ xh, Pa[2, 2]])
        sb[k] = m.sigma(K.B(k))
    return r, q, s_pos, s_vel, s_att, sb


def test_solution_from_values_equals_the_per_node_formulas(drive_setup):
    """`vehnav.graph.output.solution_from_values` (all nodes at once) = the per-node
    formulas, to 1e-12 relative, on a strategy-4 graph's values and marginals."""
    from vehnav.graph.output import solution_from_values

    b, vf, values = _graph(drive_setup, 4)

    class _RandomCovariances:
        """Seeded random SPD covariances per key (the interface `solution_from_values` uses)."""

        def __init__(self, dims):
            rng = np.random.default_rng(4)
            self.c = {}
            for key, d in dims:
                A = rng.normal(0, 0.1, (d, d))
                self.c[key] = A @ A.T + 1e-4 * np.eye(d)

        def cov(self, key):
            return self.c[key]

        def sigma(self, key):
            return np.sqrt(np.diag(self.c[key]))

    m = _RandomCovariances(batch._keys_dims(values))
    sol = solution_from_values(b.t_nodes, values, m)
    r, q, s_pos, s_vel, s_att, sb = _reference_solution_arrays(b.t_nodes, values, m)
    assert np.array_equal(sol.r_e, r) and np.allclose(sol.q_e_b, q, rtol=0, atol=1e-15)
    for got, ref in ((sol.sigma_pos_enu_m, s_pos), (sol.sigma_vel_enu_mps, s_vel), (sol.sigma_rpa_rad, s_att)):
        assert np.allclose(got, ref, rtol=1e-12, atol=0)
    assert np.allclose(sol.calibration_sigma["gyro_bias_z_radps"], sb[:, 5], rtol=1e-12, atol=0)
    assert np.array_equal(sol.calibration["yrs_bias_radps"],
                          np.array([-values.atVector(K.G(k))[2] for k in range(len(b.t_nodes))]))
    bare = solution_from_values(b.t_nodes, values)
    assert bare.sigma_pos_enu_m is None and np.array_equal(bare.v_e, sol.v_e)


@pytest.mark.parametrize("strategy", [2, 3, 4])
def test_merged_node_replays_give_the_same_linear_system(drive_setup, strategy):
    """`VehicleBlock.solve_replacements` (each node's GL/YRS and WSS replays as one factor)
    linearize to the same information matrix, gradient and error as the separate replays
    (which equal the CustomFactors, tests above), at a perturbed point; every original
    index is covered once."""
    b, vf, values = _graph(drive_setup, strategy)
    blk = vf.block()
    vals = _perturbed(values, 21)
    sep, merged = blk.replacements(), blk.solve_replacements()
    assert sorted(sep) == sorted(merged) and sum(f is None for f in merged.values()) > 0.8 * len(vf.glyrs_index)
    ga, gb = gtsam.NonlinearFactorGraph(), gtsam.NonlinearFactorGraph()
    for i in sorted(sep):
        ga.add(sep[i])
        if merged[i] is not None:
            gb.add(merged[i])
    blk.prepare(vals)
    try:
        la, lb = ga.linearize(vals), gb.linearize(vals)
    finally:
        blk.release()
    ordering = gtsam.Ordering()
    for k in sorted(set(la.keys())):
        ordering.push_back(k)
    Ha, ha = la.hessian(ordering)
    Hb, hb = lb.hessian(ordering)
    assert np.max(np.abs(Ha - Hb)) <= 1e-10 * np.max(np.abs(Ha))
    assert np.max(np.abs(ha - hb)) <= 1e-10 * max(np.max(np.abs(ha)), 1.0)
    zero = vals.zeroVectors()
    assert la.error(zero) == pytest.approx(lb.error(zero), rel=1e-12)
    assert lb.error(zero) == pytest.approx(blk.error(vals), rel=1e-10)


def test_builder_estimate_iono_adds_one_prior_and_the_key_to_every_dd_factor(drive_setup):
    """`BuildOptions.estimate_iono`: ``IONO`` with one zero-mean prior whose sigmas are the
    [gnss] table's magnitudes, on every DD epoch factor; none when the table has no
    ionosphere; refused with unbundled DD factors (they have no ionosphere columns)."""
    import dataclasses

    from vehnav.graph.builder import BuildOptions, GraphBuilder

    drive, imu, base_e, tn, Ts, vs, eps = drive_setup
    g = drive.config.gnss
    assert g.iono_zenith_l1_m > 0 and g.iono_gradient_ppm > 0
    b, _, values = _graph_gnss(drive_setup, estimate_iono=True)
    priors = [b.graph.at(i) for i in range(b.graph.size()) if list(b.graph.at(i).keys()) == [K.IONO]]
    assert len(priors) == 1
    np.testing.assert_allclose(priors[0].noiseModel().sigmas(), [g.iono_zenith_l1_m, g.iono_gradient_ppm,
                                                                  g.iono_gradient_ppm])
    np.testing.assert_array_equal(values.atVector(K.IONO), np.zeros(3))
    assert b.dd_models and all(list(f.keys())[-1] == K.IONO for m, f in b.dd_models.values())
    cfg0 = dataclasses.replace(drive.config, gnss=dataclasses.replace(g, iono_zenith_l1_m=0.0, iono_gradient_ppm=0.0))
    b0 = GraphBuilder(cfg0, imu, base_e, BuildOptions(strategy=1, estimate_iono=True))
    b0.add_nodes(tn, Ts, vs, eps)
    assert not b0.initial.exists(K.IONO) and all(m.iono_key is None for m, _ in b0.dd_models.values())
    # a zero magnitude holds its parameter at zero (sigma 1e-4), the other stays the table's
    cfg1 = dataclasses.replace(drive.config, gnss=dataclasses.replace(g, iono_zenith_l1_m=0.0))
    b1 = GraphBuilder(cfg1, imu, base_e, BuildOptions(strategy=1, estimate_iono=True))
    np.testing.assert_allclose(b1.iono_sigma, [1e-4, g.iono_gradient_ppm, g.iono_gradient_ppm])
    with pytest.raises(ValueError, match="bundle_epoch"):
        GraphBuilder(drive.config, imu, base_e, BuildOptions(estimate_iono=True, bundle_epoch=False))
