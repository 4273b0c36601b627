"""V-Tiger (Kosaka, Kosaka and Kosaka 2020): virtual closed-loop time responses from one step
experiment, and controller tuning on them.

* :mod:`methods.vtiger.extension`: the periodic extension of step data (eqs 2–3) and its checks;
* :mod:`methods.vtiger.virtual_loop`: the virtual response of any controller (eqs 7–9), batched;
* :mod:`methods.vtiger.virtual_model`: the step experiment as V-Tiger reads it and the virtual
  figures of a population of candidates (shared by the method and the predictors);
* :mod:`methods.vtiger.method`: the tuning method (section 2.2), :class:`~methods.vtiger.method.VTiger`.

This package face hands on the virtual-response machinery only; the method is imported from
:mod:`methods.vtiger.method` (it builds on :mod:`methods.base`, which the machinery lies below).
"""

from methods.vtiger.extension import (
    extend,
    frf_relative_error,
    periodic_extension,
    steady_levels,
    tail_continuation,
    window_drift,
)
from methods.vtiger.virtual_loop import VirtualLoop, VirtualResponse, virtual_response
from methods.vtiger.virtual_model import StepData, StepOptions, VirtualModel

__all__ = ["StepData", "StepOptions", "VirtualLoop", "VirtualModel", "VirtualResponse", "extend", "frf_relative_error",
           "periodic_extension", "steady_levels", "tail_continuation", "virtual_response", "window_drift"]
