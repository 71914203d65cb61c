"""The batch solution's ``fix`` flag per epoch after a partial fix
(`vehnav.graph.ambiguity.AmbiguityFix.epoch_fixed`), and the QR fallback of the joint
marginal (`vehnav.graph.bayes_tree_marginals.qr_joint_covariance`)."""

from types import SimpleNamespace

import gtsam
import numpy as np

from vehnav.factors import keys as K
from vehnav.gnss.lambda_ils import FixResult
from vehnav.graph.ambiguity import AmbiguityFix
from vehnav.graph.bayes_tree_marginals import qr_joint_covariance


def _fix(partial: bool):
    keys = [K.N(1, "L1"), K.N(2, "L1")]                  # K.N(0, "L1") is the pinned one
    Zp = np.array([[1.0], [0.0]]) if partial else np.eye(2)
    fr = FixResult(fixed=True, n_fixed=Zp.shape[1], ratio=5.0, Zp=Zp, zp=np.zeros(Zp.shape[1]),
                   a_fixed=None if partial else np.zeros(2), success_rate=1.0, partial=partial)
    return AmbiguityFix(keys, np.zeros(2), np.zeros(2), fr, 0, Q=np.diag([0.1 ** 2, 0.1 ** 2]))


def _epoch(arcs):
    n = len(arcs)
    D = np.zeros((n - 1, n))
    D[:, 0], D[np.arange(n - 1), np.arange(1, n)] = 1.0, -1.0
    return SimpleNamespace(arc=np.array(arcs), D=D, dd_phase_m={"L1": np.zeros(n - 1)})


def test_a_partial_fix_flags_only_the_epochs_whose_ambiguities_are_all_fixed():
    fx = _fix(partial=True)
    assert fx.epoch_fixed(_epoch([0, 1]), ("L1",), 0.02)          # the pinned and the fixed arc
    assert not fx.epoch_fixed(_epoch([0, 1, 2]), ("L1",), 0.02)   # arc 2 is still float (0.1 cycles)
    assert _fix(partial=False).epoch_fixed(_epoch([0, 1, 2]), ("L1",), 0.02)


def test_qr_joint_covariance_equals_gtsams_marginals():
    rng = np.random.default_rng(3)
    g = gtsam.GaussianFactorGraph()
    keys = [gtsam.symbol("n", i) for i in range(4)]
    for i in range(4):
        g.add(keys[i], rng.normal(size=(1, 1)) + 2.0, rng.normal(size=1), gtsam.noiseModel.Unit.Create(1))
    for i in range(3):
        g.add(keys[i], rng.normal(size=(1, 1)), keys[i + 1], rng.normal(size=(1, 1)), rng.normal(size=1),
              gtsam.noiseModel.Unit.Create(1))
    vv = gtsam.VectorValues()
    for k in keys:
        vv.insert(k, np.zeros(1))
    want = gtsam.Marginals(g, vv).jointMarginalCovariance(gtsam.KeyVector(keys[1:3])).fullMatrix()
    assert np.allclose(qr_joint_covariance(g, keys[1:3]), want, rtol=1e-10, atol=1e-14)
