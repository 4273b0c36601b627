"""Optimisers: closed-form least squares and population optimisers of batch costs."""

from methods.optim.base import Bounds, OptimResult, Optimiser, finite_costs

__all__ = ["Bounds", "OptimResult", "Optimiser", "finite_costs"]
