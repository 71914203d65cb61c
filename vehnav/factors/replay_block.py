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
    """`replacements`, `indices` and `linearize` over the subclass's ``_replay`` and its
    ``prepare(values)`` / ``release()``."""

    _replay: dict[int, gtsam.CustomFactor]

    def prepare(self, values) -> None:
        raise NotImplementedError

    def release(self) -> None:
        raise NotImplementedError

    def replacements(self) -> dict[int, gtsam.CustomFactor]:
        """Graph index -> replay factor (same keys and noise model as the original)."""
        return dict(self._replay)

    @property
    def indices(self) -> list[int]:
        return sorted(self._replay)

    def linearize(self, values) -> list[gtsam.GaussianFactor]:
        """The block's factors linearized at ``values``, in the order of `indices`."""
        self.prepare(values)
        try:
            return [self._replay[i].linearize(values) for i in self.indices]
        finally:
            self.release()


__all__ = ["ReplayBlock"]
