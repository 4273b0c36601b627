"""Solvers of tuning problems: least squares (and instrumental variables), CMA-ES and PSO."""

from methods.optim.base import OptimResult, ProgressLog, Solver
from methods.optim.cmaes import CMAES
from methods.optim.least_squares import LeastSquares
from methods.optim.pso import PSO

__all__ = ["CMAES", "PSO", "LeastSquares", "OptimResult", "ProgressLog", "Solver"]
