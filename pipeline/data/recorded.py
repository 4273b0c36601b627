"""Recorded data from a real machine as a first-class input (``plant=recorded``), and its CSV form.

The file is a CSV with a header and columns ``t, r, u, y`` (seconds, reference, plant input,
measured output), one row per sample at a constant sampling time, and optionally ``y_iv``: the
output of a second experiment with the same input and independent noise, used as instrument. A
multivariable record has ``t, r1…rn, u1…un, y1…yn`` (optionally ``y_iv1…y_ivn``), as a
multivariable run's ``experiment.csv``.
A repeated experiment (the V-Tiger paper's DC motor: 50 runs for time-synchronous averaging) has
a ``run`` column: the runs one after another, each with the same time column and reference. The
pipeline writes its own repeated experiments in this form (``experiment.csv``, :func:`to_frame`), so a
simulated data set can be tuned again as recorded data. The file is read by
:func:`pipeline.data.files.read_columns`. There is no simulator behind it, so the validate stage
reports only what the data can predict.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError, DataError
from methods.core.experiment import Experiment
from methods.core.mimo import MIMOExperiment
from pipeline.data.files import read_columns, sample_time

REQUIRED = ("t", "r", "u", "y")
#: Columns a recorded file may have besides: the instrument experiment's output, the run number.
OPTIONAL = ("y_iv", "run")


class RecordedData:
    """A recorded experiment read from ``path`` (the ``plant=recorded`` config; not a simulator).

    Parameters
    ----------
    path : str
        CSV file (columns t, r, u, y and optionally y_iv). Relative paths are taken from the
        folder the pipeline was launched in.
    name : str
        Name used in summaries (default: the file's stem).
    loop : str
        How the data was taken: ``closed`` (with the initial controller) or ``open``.
    initial_params : mapping, optional
        The gains of the controller that took the data (FRIT and the predictions use it). None: the
        sidecar's (:func:`sidecar_path`), else unknown.
    """

    def __init__(self, path: str | None = None, name: str | None = None, loop: str = "closed",
                 initial_params: Mapping[str, float] | None = None):
        if not path:
            raise ConfigError("path", "no data file given (set plant.path=<file.csv>)")
        self.path = Path(path)
        self.name = name or self.path.stem
        self.loop = checks.choice(loop, "loop", ("closed", "open"))
        gains = checks.optional(checks.mapping, initial_params, "initial_params", "named gains {KP: .., KI: ..}")
        self.initial_params = None if gains is None else dict(gains)
        self._read: dict[tuple[str, Path], Any] = {}  # (each file read and checked once per run)

    def resolved(self, base_dir: Path | None) -> Path:
        return self.path if self.path.is_absolute() or base_dir is None else base_dir / self.path

    def initial_gains(self, base_dir: Path | None = None) -> tuple[dict[str, float] | None, str]:
        """The gains of the controller that took the data and where they come from (``plant.initial_params``,
        the sidecar file, or None: unknown)."""
        if self.initial_params is not None:
            return self.initial_params, "plant.initial_params"
        side = sidecar_path(self.resolved(base_dir))
        gains = self.sidecar(base_dir).get("initial_params")
        return (dict(gains), str(side)) if gains else (None, "")

    def sidecar(self, base_dir: Path | None = None) -> dict[str, Any]:
        """The sidecar document beside the file (``{}`` when there is none), checked: a JSON object
        whose ``loop`` agrees with ``plant.loop`` and whose ``initial_params`` are named numbers (its
        ``ts`` is checked against the file's time column by :meth:`load`)."""
        side = sidecar_path(self.resolved(base_dir))
        if ("sidecar", side) not in self._read:
            self._read["sidecar", side] = self._check_sidecar(side) if side.is_file() else {}
        return self._read["sidecar", side]

    def _check_sidecar(self, side: Path) -> dict[str, Any]:
        key = str(side)
        try:
            doc = json.loads(side.read_text())
        except (ValueError, OSError) as err:
            raise DataError(key, f"not a JSON document: {err}") from None
        if not isinstance(doc, dict):
            raise DataError(key, f"expected a JSON object {{\"initial_params\": {{...}}, \"loop\": ..., \"ts\": ...}}, "
                                 f"got a {type(doc).__name__}")
        gains = doc.get("initial_params")
        if gains is not None:
            if not isinstance(gains, dict) or not all(isinstance(k, str) for k in gains):
                raise DataError(key, f"initial_params must be a name -> value map, got {gains!r}")
            for name, v in gains.items():
                if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                    raise DataError(key, f"initial_params.{name} must be a finite number, got {v!r}")
        loop = doc.get("loop")
        if loop is not None and loop != self.loop:
            raise DataError(key, f"says the data was taken in loop={loop!r}, and plant.loop={self.loop!r}: set "
                                 f"plant.loop={loop} or correct the sidecar")
        ts = doc.get("ts")
        if ts is not None and (isinstance(ts, bool) or not isinstance(ts, int | float) or not ts > 0):
            raise DataError(key, f"ts must be a positive number of seconds, got {ts!r}")
        return doc

    def load(self, base_dir: Path | None = None) -> Experiment | MIMOExperiment:
        """Read and check the file; return it as an :class:`Experiment`.

        Raises
        ------
        DataError
            Naming the file for a missing, empty or malformed file, a missing column, NaN or inf,
            mismatched column lengths, or a non-uniform or non-increasing time column.
        """
        path = self.resolved(base_dir)
        if ("data", path) not in self._read:  # (the automatic reference model reads it before acquire does)
            self._read["data", path] = self._load(path, base_dir)
        return self._read["data", path]

    def channels(self, base_dir: Path | None = None) -> int:
        """How many loops the file holds: 1 for ``t, r, u, y``; n for a multivariable record's
        ``t, r1…rn, u1…un, y1…yn`` (and ``y_iv1…`` for instruments), read from its header."""
        path = self.resolved(base_dir)
        if ("channels", path) not in self._read:
            self._read["channels", path] = _channels(path)
        return self._read["channels", path]

    def _load(self, path: Path, base_dir: Path | None) -> Experiment | MIMOExperiment:
        key = str(path)
        n = self.channels(base_dir)
        if n > 1:
            return self._load_mimo(path, n)
        arrays = read_columns(path, REQUIRED, OPTIONAL)
        meta = {"plant": self.name, "loop": self.loop, "source": key, "recorded": True}
        if "run" in arrays:
            exp = self._repeated(arrays, key, meta)
        else:
            t = arrays["t"]
            exp = Experiment(ts=sample_time(t, key), t=t - t[0], r=arrays["r"], u=arrays["u"], y=arrays["y"],
                             y_iv=arrays.get("y_iv"), meta=meta)
        for col in ("u", "y"):
            if np.ptp(arrays[col]) == 0:
                raise DataError(key, f"column {col} is constant ({arrays[col][0]:g} throughout): the record shows no "
                                     f"response to tune from (was the {'input' if col == 'u' else 'output'} logged?)")
        ts = self.sidecar(base_dir).get("ts")
        if ts is not None and not np.isclose(ts, exp.ts, rtol=1e-6, atol=0):
            raise DataError(str(sidecar_path(path)), f"says ts={ts:g} s, and the time column of {path.name} is sampled "
                                                     f"at {exp.ts:g} s: correct one of them")
        return exp

    def _load_mimo(self, path: Path, n: int) -> MIMOExperiment:
        """A multivariable record (the form ``experiment.csv`` of a multivariable run has)."""
        key = str(path)
        names = [f"{c}{i}" for c in ("r", "u", "y") for i in range(1, n + 1)]
        arrays = read_columns(path, ["t", *names], [f"y_iv{i}" for i in range(1, n + 1)])
        for col in (f"{c}{i}" for c in ("u", "y") for i in range(1, n + 1)):
            if np.ptp(arrays[col]) == 0:
                raise DataError(key, f"column {col} is constant ({arrays[col][0]:g} throughout): the record shows no "
                                     "response to tune from")
        iv = [arrays.get(f"y_iv{i}") for i in range(1, n + 1)]
        if any(v is not None for v in iv) and not all(v is not None for v in iv):
            raise DataError(key, f"instrument columns y_iv1 … y_iv{n}: some are missing")
        stack = lambda c: np.column_stack([arrays[f"{c}{i}"] for i in range(1, n + 1)])
        meta = {"plant": self.name, "loop": self.loop, "source": key, "recorded": True}
        return MIMOExperiment(sample_time(arrays["t"], key), r=stack("r"), u=stack("u"), y=stack("y"), meta=meta,
                              y_iv=np.column_stack(iv) if iv[0] is not None else None)

    @staticmethod
    def _repeated(arrays: dict[str, np.ndarray], key: str, meta: dict) -> Experiment:
        """The runs of a repeated experiment (rows grouped by ``run``, in file order)."""
        run = arrays["run"]
        ids, first = np.unique(run, return_index=True)
        ids = ids[np.argsort(first)]
        rows = [np.flatnonzero(run == i) for i in ids]
        if any(np.any(np.diff(r) != 1) for r in rows):
            raise DataError(key, "the rows of each run must be consecutive (column run)")
        sizes = {len(r) for r in rows}
        if len(sizes) > 1:
            raise DataError(key, f"runs of different lengths ({min(sizes)} to {max(sizes)} samples): "
                                 "time-synchronous runs need the same number of samples")
        if min(sizes) < 2:
            raise DataError(key, f"each run holds {min(sizes)} sample(s) (column run numbers {len(rows)} runs): a run "
                                 "needs at least 2 samples; is the file one row per run instead of one row per sample?")
        t0, r0 = arrays["t"][rows[0]], arrays["r"][rows[0]]
        for i, idx in zip(ids[1:], rows[1:], strict=True):
            tolerance = 1e-9 + 1e-6 * abs(t0[-1])
            if not np.allclose(arrays["t"][idx] - arrays["t"][idx[0]], t0 - t0[0], rtol=0, atol=tolerance):
                raise DataError(key, f"run {i:g} has a different time column from run {ids[0]:g}")
            if not np.allclose(arrays["r"][idx], r0, rtol=1e-9, atol=1e-12):
                raise DataError(key, f"run {i:g} has a different reference from run {ids[0]:g}")
        ts = sample_time(t0, key)
        u_runs = np.array([arrays["u"][idx] for idx in rows])
        y_runs = np.array([arrays["y"][idx] for idx in rows])
        meta = dict(meta, repeats=len(rows))
        return Experiment(ts=ts, t=t0 - t0[0], r=r0, u=u_runs[0], y=y_runs[0], meta=meta, u_runs=u_runs,
                          y_runs=y_runs)


def _channels(path: Path) -> int:
    """1, or the n of the columns u1 … un of a multivariable record (its header only is read)."""
    import pandas as pd

    if not path.is_file():
        return 1  # (the reader names the missing file)
    try:
        header = [str(c).strip() for c in pd.read_csv(path, nrows=0, skipinitialspace=True).columns]
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError):
        return 1
    if "u" in header or "u1" not in header:
        return 1
    n = 1
    while f"u{n + 1}" in header:
        n += 1
    return n


def sidecar_path(csv: Path) -> Path:
    """The file beside a recorded CSV that states how the data was taken (``run1.csv`` → ``run1.json``)."""
    return Path(csv).with_suffix(".json")


def sidecar(exp: Experiment, initial_params: Mapping[str, float] | None, controller: str | None) -> dict[str, Any]:
    """The sidecar document of an experiment the pipeline writes: the controller that took it."""
    return {"plant": exp.meta.get("plant"), "loop": exp.meta.get("loop"), "ts": float(exp.ts),
            "controller": controller, "initial_params": dict(initial_params) if initial_params else None}


def to_frame(exp: Experiment):
    """The data as a pandas DataFrame with columns t, r, u, y (and y_iv); a repeated experiment as its
    runs one after another with a ``run`` column (the form :class:`RecordedData` reads)."""
    import pandas as pd

    if exp.u_runs is not None and exp.y_runs is not None:
        runs = exp.u_runs.shape[0]
        return pd.DataFrame({"t": np.tile(exp.t, runs), "r": np.tile(exp.r, runs), "u": exp.u_runs.ravel(),
                             "y": exp.y_runs.ravel(), "run": np.repeat(np.arange(runs), exp.n)})
    cols = {"t": exp.t, "r": exp.r, "u": exp.u, "y": exp.y}
    if exp.y_iv is not None:
        cols["y_iv"] = exp.y_iv
    return pd.DataFrame(cols)
