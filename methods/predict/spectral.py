"""The prediction of a tuned 1-DOF loop from arbitrary data: a nonparametric frequency response.

The plant's frequency response is the joint input–output estimate G = P_ry / P_ru (Welch cross
spectra of the exogenous signal r with y and with u: in closed loop the noise the feedback puts
into u does not bias it; in open loop r is u and this is P_uy / P_uu). Its relative variance per
bin is (1 − γ²_ry)/(2 n γ²_ry) + (1 − γ²_ru)/(2 n γ²_ru), γ² the coherences over n averaged
segments; bins with a coherence below ``MIN_COHERENCE`` are where the data says nothing. With the
tuned controller K: L = G K, T = L/(1 + L) and the input r → u, K/(1 + L); their inverse DFT on the
Welch grid gives the step response (the segments must be longer than the tuned loop's settling).
The band samples G within its confidence region.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import signal

from methods.core.errors import DataError
from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.predict.common import bands_from, low_frequency_sign, margins_of, step_figures_of

#: Coherence below which a bin is counted as unknown.
MIN_COHERENCE = 0.5
#: Samples of G drawn for the band.
DRAWS = 12


def spectral_prediction(data: Experiment, result: TuningResult, seed: Any = None,
                        segment: int | None = None) -> Prediction:
    """The tuned loop from the joint input-output frequency response estimate (see the module doc)."""
    u, y = data.average()
    r = np.asarray(data.r, dtype=float)
    n = data.n
    nper = segment or int(max(64, n // 2))  # three half-overlapping segments: resolution before averaging
    if float(np.std(r)) == 0:
        raise DataError(data.meta.get("source", "data"), "r is constant: nothing to estimate a frequency response from")
    fs = 1.0 / data.ts
    kw = {"fs": fs, "nperseg": nper, "detrend": "constant"}
    f, pry = signal.csd(r, y, **kw)
    _, pru = signal.csd(r, u, **kw)
    _, cy = signal.coherence(r, y, **kw)
    _, cu = signal.coherence(r, u, **kw)
    segments = max(1, 2 * n // nper - 1)  # (50 % overlap)
    with np.errstate(all="ignore"):
        g = pry / pru
        rel = np.sqrt((1 - cy) / (2 * segments * cy) + (1 - cu) / (2 * segments * cu))
    known = (cy >= MIN_COHERENCE) & (cu >= MIN_COHERENCE) & (f > 0) & np.isfinite(g)
    if known.sum() < 4:
        raise DataError(data.meta.get("source", "data"), f"the coherence of r with u and y is below {MIN_COHERENCE} "
                                                         "almost everywhere: the data say nothing of G")
    w = 2 * np.pi * f
    with np.errstate(divide="ignore", invalid="ignore"):  # (an integrator at the DC bin)
        k = result.controller.tf(result.controller_theta).freqresp(w)
    t = np.arange(nper) * data.ts
    kt = result.controller.tf(result.controller_theta)
    point, unknown, yv, uv = _figures(g, k, w, known, t, nper, kt)
    point["low_frequency_sign"] = low_frequency_sign(g[known], w[known], kt)
    rng = np.random.default_rng(seed)
    samples = []
    for _ in range(DRAWS):
        z = (rng.standard_normal(g.size) + 1j * rng.standard_normal(g.size)) / np.sqrt(2)
        samples.append(_figures(g * (1 + np.nan_to_num(rel) * z), k, w, known, t, nper, kt)[0])
    band_hz = float(f[known].max())
    return Prediction(figures=point, bands=bands_from(samples, point), unknown=tuple(unknown), step_y=yv, step_u=uv,
                      source="the tuned loop on the plant's frequency response estimated from the data (joint "
                             "input-output, Welch)",
                      notes=(f"band: {DRAWS} frequency responses drawn within the estimate's confidence "
                             f"(coherence, {segments} segments of {nper * data.ts:g} s)",
                             f"the data knows G up to {band_hz:.3g} Hz (coherence >= {MIN_COHERENCE})"))


def _figures(g, k, w, known, t, nper, kt) -> tuple[dict[str, float], list[str], np.ndarray, np.ndarray]:
    with np.errstate(all="ignore"):
        loop = g * k
        gk = np.where(known, loop, 0.0)  # where the data says nothing, no loop gain is assumed
        tr = gk / (1 + gk)
        ur = np.where(known, k / (1 + gk), 0.0)
    tr[0], ur[0] = 1.0, 0.0  # an integrating loop: y follows a step, u returns
    h, hu = np.fft.irfft(tr, nper), np.fft.irfft(ur, nper)
    y, u = np.cumsum(h), np.cumsum(hu)
    figs = step_figures_of(t, y, u, 1.0)
    margins, unknown, _ = margins_of(g, w, known, kt, spread=False)
    figs.update(margins)
    return figs, unknown, y, u
