"""Cached linearization of Python factors for the incremental solver.

The ambiguity keys connect every epoch in the fixed-lag window, so nearly every iSAM2
update re-eliminates the whole window, which re-linearizes every factor at its (mostly
unchanged) linearization point; `cached_linearization` returns the stored result of a
repeated call at the same point, bit for bit.
"""

from __future__ import annotations

import functools

import gtsam
import numpy as np


@functools.lru_cache(maxsize=4096)
def _key_reader(key):
    """Function reading a key's value from a `gtsam.Values` exactly, as the bytes of its
    flat float64 array or the hex string of a double (keys.py types): equal results,
    bit-identical values (cheaper to compare than arrays: ~0.1 us vs 5 us)."""
    c = chr(gtsam.Symbol(key).chr())
    if c == "x":
        return lambda v: v.atPose3(key).matrix().tobytes()
    if c == "b":
        return lambda v: v.atConstantBias(key).vector().tobytes()
    if _is_scalar(key):
        return lambda v: v.atDouble(key).hex()
    return lambda v: np.asarray(v.atVector(key), float).tobytes()


def _tangent_slices(values: gtsam.Values, keys) -> list[slice]:
    """The column range of each of ``keys`` in a Jacobian over them, in order."""
    zero, col, out = values.zeroVectors(), 0, []
    for k in keys:
        d = zero.at(k).size
        out.append(slice(col, col + d))
        col += d
    return out


def cached_linearization(factor) -> gtsam.CustomFactor:
    """The same factor (whitened: unit noise, whitened residual and Jacobians of
    ``factor.linearize``), remembering its last linearization point.

    Why: the ambiguity keys connect every epoch in the window, so nearly every iSAM2
    update re-eliminates the whole window in batch, which re-linearizes *every* factor at
    the (mostly unchanged) linearization point; a Python DD factor costs ~1.5 ms per
    linearization (measured on the racetrack drive: 6 per step). A repeated call at the
    same point returns the stored result (bit-identical)."""
    keys = list(factor.keys())
    readers = [_key_reader(k) for k in keys]
    state = {"x": None, "slices": None}

    def error(this, values, H):
        x = [r(values) for r in readers]
        if x != state["x"]:
            A, b = factor.linearize(values).jacobian()
            if state["slices"] is None:           # the keys' tangent dimensions, once
                state["slices"] = _tangent_slices(values, keys)
            state.update(x=x, e=-b, blocks=[A[:, s] for s in state["slices"]])
        if H is not None:
            for i, blk in enumerate(state["blocks"]):
                H[i] = blk
        return state["e"]

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(factor.dim()), keys, error)


# vehicle factor kinds (`vehnav.factors.vehicle_block.FactorSpec`) that keep their own last
# linearization (`vehnav.factors.glyrs.LastPoint`): not wrapped by `cached_linearization`
SELF_CACHING = ("glyrs", "wss_gy")


def cache_python_factors(factors, skip=()):
    """``factors`` with each Python factor, except those at the indices ``skip``, wrapped by
    `cached_linearization`."""
    out = gtsam.NonlinearFactorGraph()
    for i in range(factors.size()):
        f = factors.at(i)
        out.add(cached_linearization(f) if isinstance(f, gtsam.CustomFactor) and i not in skip else f)
    return out


def copy_variable(out: gtsam.Values, key: int, src: gtsam.Values) -> None:
    """Insert variable ``key`` of ``src`` into ``out`` (types as `_key_reader`)."""
    c = chr(gtsam.Symbol(key).chr())
    if c == "x":
        out.insert(key, src.atPose3(key))
    elif c == "b":
        out.insert(key, src.atConstantBias(key))
    elif _is_scalar(key):
        out.insert(key, src.atDouble(key))
    else:
        out.insert(key, np.asarray(src.atVector(key), float))


def anchored_linearization(factor, anchor: gtsam.Values) -> gtsam.CustomFactor:
    """``factor`` (whitened, as `cached_linearization`, and remembering its last point)
    linearized with the variables in ``anchor`` (vector or scalar variables) at their
    ``anchor`` values instead of the solver's linearization point ``theta``, shifted back to
    ``theta`` to first order: residual ``e(x') + A_a (theta_a - anchor_a)``, Jacobians
    ``A(x')``, with ``x'`` = ``theta`` with the anchored variables replaced.

    Why: iSAM2's `marginalizeLeaves` fixes the linearization point of every variable the
    marginal factor touches, so in the fixed-lag smoother the drive-wide calibration
    variables keep their values of the first marginalization for the whole drive and
    every new factor is linearized there. Anchored at the current estimate (the filter's
    choice: each H at the state of its epoch), a factor's Jacobians see the calibration
    as it is now (docs/design.md, "Fixed linearization points")."""
    keys = list(factor.keys())
    anchored = [j for j, k in enumerate(keys) if anchor.exists(k)]
    a_vals = [np.atleast_1d(anchor.atDouble(keys[j]) if _is_scalar(keys[j]) else anchor.atVector(keys[j]))
              for j in anchored]
    readers = [_key_reader(k) for k in keys]
    state = {"x": None, "cols": None}

    def error(this, values, H):
        x = [r(values) for r in readers]
        if x != state["x"]:
            vals = gtsam.Values()
            for j, k in enumerate(keys):
                copy_variable(vals, k, anchor if j in anchored else values)
            A, b = factor.linearize(vals).jacobian()
            if state["cols"] is None:                 # the keys' tangent dimensions, once
                state["cols"] = _tangent_slices(vals, keys)
            cols = state["cols"]
            e = -np.asarray(b, float)
            for j, a in zip(anchored, a_vals):
                theta = np.atleast_1d(values.atDouble(keys[j]) if _is_scalar(keys[j]) else values.atVector(keys[j]))
                e = e + A[:, cols[j]] @ (theta - a)
            state.update(x=x, e=e, blocks=[A[:, s] for s in cols])
        if H is not None:
            for i, blk in enumerate(state["blocks"]):
                H[i] = blk
        return state["e"]

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(factor.dim()), keys, error)


def _is_scalar(key: int) -> bool:
    """A double in the graph (keys.py): the ambiguities and the WSS scale ``S``."""
    c, i = chr(gtsam.Symbol(key).chr()), gtsam.Symbol(key).index()
    return c in "nop" or (c == "c" and i == 0)
