"""The one Gauss-Markov discretization (shared by sim, EKF and graph)."""

import numpy as np
import pytest

from vehnav.ekf import dynamics
from vehnav.factors import bias
from vehnav.models.processes import gauss_markov_discrete


def test_exact_discretization_composes_and_is_shared():
    phi, q = gauss_markov_discrete(2.0, 100.0, 0.5)
    assert phi == pytest.approx(np.exp(-0.005)) and q == pytest.approx(4.0 * (1 - np.exp(-0.01)), rel=1e-14)
    # two half steps equal one step: phi^2 and phi^2 q + q
    phi1, q1 = gauss_markov_discrete(2.0, 100.0, 1.0)
    assert phi1 == pytest.approx(phi**2, rel=1e-15) and q1 == pytest.approx(phi**2 * q + q, rel=1e-12)
    assert dynamics.gauss_markov_discrete is gauss_markov_discrete
    p, sw = bias.gm_discrete([2.0], [100.0], 0.5)
    assert p[0] == phi and sw[0] == pytest.approx(np.sqrt(q), rel=1e-15)
    with pytest.raises(ValueError, match="time constants"):
        gauss_markov_discrete(1.0, 0.0, 1.0)
