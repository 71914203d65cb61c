"""What the batch LM (`vehnav.graph.batch.optimize`'s ``blocks``) needs of a vectorized
factor block: the base of `vehnav.factors.vehicle_block.VehicleBlock` and
`vehnav.factors.gnss_dd_block.DDBlock`.

A block evaluates a family of factors for all nodes at once (`prepare`: residuals and
Jacobians into arrays; `release`: drop them). GTSAM still does the whitening and builds
the linear factors: each original CustomFactor is replaced in the graph by a *replay*
factor with the same keys and noise model whose callback only copies its rows of those
arrays (``_replay``: graph index -> replay factor, set by the subclass)."""

from __future__ import annotations

import gtsam


class ReplayBlock:
    """`replacements`, `solve_replacements`, `indices` and `linearize` over the subclass's ``_replay`` and its
    ``prepare(values)`` / ``release()``."""

    _replay: dict[int, gtsam.CustomFactor]

    def prepare(self, values) -> None:
        raise NotImplementedError

    def release(self) -> None:
        raise NotImplementedError

    def replacements(self) -> dict[int, gtsam.CustomFactor]:
        """Graph index -> replay factor (same keys and noise model as the original)."""
        return dict(self._replay)

    def solve_replacements(self) -> dict[int, gtsam.CustomFactor | None]:
        """What `vehnav.graph.batch.optimize` swaps in: `replacements` unless a subclass
        merges factors (an index mapped to None is covered by a merged factor elsewhere)."""
        return self.replacements()

    @property
    def indices(self) -> list[int]:
        return sorted(self._replay)

    def _replay_factor_of(self, noise, keys, rows) -> gtsam.CustomFactor:
        """A replay factor: ``rows()`` gives its residual rows and the list of its Jacobian
        blocks from the arrays of the last `prepare`, or None once released (then the
        callback raises a `RuntimeError` naming the block: no stale answers)."""
        name = type(self).__name__

        def error(this, values, H):
            out = rows()
            if out is None:
                raise RuntimeError(f"{name} replay factor used outside prepare()/release()")
            z, blocks = out
            if H is not None:
                # one `extend` instead of an assignment per key (~25 % of the callback)
                H.clear()
                H.extend(blocks)
            return z

        return gtsam.CustomFactor(noise, keys, error)

    def linearize(self, values) -> list[gtsam.GaussianFactor]:
        """The block's factors linearized at ``values``, in the order of `indices`."""
        self.prepare(values)
        try:
            return [self._replay[i].linearize(values) for i in self.indices]
        finally:
            self.release()


__all__ = ["ReplayBlock"]
