"""Read many poses / vectors of a `gtsam.Values` at once (the batch smoother's blocks).

`values.atPose3(k).rotation().matrix()` key by key costs ~3 us per key from Python (the
vectorized vehicle and DD blocks read ~5000 keys per linearization);
`gtsam.utilities.extractPose3` / ``extractVectors`` return all poses (rows ``R``
row-major, then ``t``) or all vectors of one symbol character in one call, in the
`Values`' key order (ascending). The requested keys are located in that order by the
symbol character (a key's top byte); a count mismatch (a pose under another character,
vectors of mixed sizes) falls back to the per-key reads.
"""

from __future__ import annotations

import gtsam
import numpy as np


def _keys_of_char(values: gtsam.Values, c: int) -> np.ndarray:
    keys = np.asarray(values.keys(), dtype=np.uint64)
    return np.sort(keys[(keys >> np.uint64(56)) == np.uint64(c)])


def read_poses(values: gtsam.Values, keys) -> tuple[np.ndarray, np.ndarray]:
    """``(R (n, 3, 3), t (n, 3))`` of the Pose3 variables ``keys``."""
    keys = np.asarray(keys, dtype=np.uint64)
    if keys.size == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    chars = np.unique(keys >> np.uint64(56))
    P = gtsam.utilities.extractPose3(values)
    if chars.size == 1:
        allk = _keys_of_char(values, int(chars[0]))
        if allk.size == P.shape[0]:
            rows = np.searchsorted(allk, keys)
            if np.all(rows < allk.size) and np.array_equal(allk[np.minimum(rows, allk.size - 1)], keys):
                Q = P[rows]
                return Q[:, :9].reshape(-1, 3, 3), Q[:, 9:].copy()
    poses = [values.atPose3(int(k)) for k in keys]
    return (np.array([T.rotation().matrix() for T in poses]).reshape(-1, 3, 3),
            np.array([np.asarray(T.translation()) for T in poses]).reshape(-1, 3))


def read_vectors(values: gtsam.Values, keys, dim: int) -> np.ndarray:
    """``(n, dim)`` of the Vector variables ``keys`` (all of size ``dim``)."""
    keys = np.asarray(keys, dtype=np.uint64)
    out = np.empty((keys.size, dim))
    if keys.size == 0:
        return out
    c_of = keys >> np.uint64(56)
    for c in np.unique(c_of):
        sel = np.flatnonzero(c_of == c)
        allk = _keys_of_char(values, int(c))
        M = gtsam.utilities.extractVectors(values, chr(int(c)))
        rows = np.searchsorted(allk, keys[sel])
        if (M.ndim == 2 and M.shape == (allk.size, dim) and np.all(rows < allk.size)
                and np.array_equal(allk[np.minimum(rows, allk.size - 1)], keys[sel])):
            out[sel] = M[rows]
        else:
            out[sel] = np.array([values.atVector(int(k)) for k in keys[sel]]).reshape(-1, dim)
    return out


__all__ = ["read_poses", "read_vectors"]
