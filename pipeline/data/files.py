"""The one reader (and writer) of the project's CSV files: recorded experiments (``plant=recorded``),
replayed signals (``data=file``) and the data a run writes (``experiment.csv``, ``validation.csv``).

A file has a header row and one row per sample; every error is a
:class:`~methods.core.errors.DataError` naming the file, in one line: a missing, empty or malformed
file, a missing column, text or NaN/inf in a column, columns of different lengths, a value beyond
:data:`MAX_LEVEL`, a time column that does not increase uniformly.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "run.csv"
>>> _ = path.write_text("t,r,u,y\\n0,1,0.5,0\\n0.1,1,0.5,0.2\\n")
>>> cols = read_columns(path, ("t", "y"))
>>> cols["y"].tolist(), sample_time(cols["t"], str(path))
([0.0, 0.2], 0.1)
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from methods.core.errors import DataError

__all__ = ["MAX_LEVEL", "atomic", "read_columns", "sample_time", "write_csv"]

#: The largest magnitude of a value in a data file or of a signal's level (beyond it a logging
#: error or the wrong units is likelier than data, and a simulation would overflow).
MAX_LEVEL = 1e12


def read_columns(path: Path, required: Sequence[str], optional: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """The ``required`` (and present ``optional``) numeric columns of the CSV file at ``path``.

    Raises
    ------
    DataError
        Naming the file (see the module doc).
    """
    import pandas as pd

    key = str(path)
    if not path.is_file():
        raise DataError(key, "data file not found")
    try:
        df = pd.read_csv(path, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise DataError(key, "data file is empty") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        raise DataError(key, f"malformed CSV: {str(err).splitlines()[0]}") from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise DataError(key, f"missing column(s) {', '.join(missing)}; found {', '.join(df.columns) or 'none'}")
    if len(df) < 2:
        raise DataError(key, f"needs at least 2 samples, has {len(df)}")
    arrays = {}
    for c in [*required, *(c for c in optional if c in df.columns)]:
        values = pd.to_numeric(df[c], errors="coerce")
        text = values.isna() & df[c].notna()
        if text.any():
            row = int(np.flatnonzero(text.to_numpy())[0])
            raise DataError(key, f"column {c} row {row + 2}: not a number ({df[c].iloc[row]!r})")
        arrays[c] = values.to_numpy(dtype=float)
    lengths = {c: int(np.flatnonzero(~np.isnan(v))[-1]) + 1 if np.any(~np.isnan(v)) else 0 for c, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise DataError(key, f"mismatched column lengths ({', '.join(f'{c}={n}' for c, n in lengths.items())})")
    for c, v in arrays.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise DataError(key, f"column {c} row {bad[0] + 2}: {v[bad[0]]} (NaN or inf in data)")
        huge = np.flatnonzero(np.abs(v) > MAX_LEVEL)
        if huge.size:
            raise DataError(key, f"column {c} row {huge[0] + 2}: {v[huge[0]]:g} is beyond ±{MAX_LEVEL:g} "
                                 "(a logging error? rescale the units)")
    return arrays


def sample_time(t: np.ndarray, key: str) -> float:
    """The constant sampling time of the time column ``t`` (errors name ``key``, the file)."""
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise DataError(key, f"time column t must increase; row {int(np.flatnonzero(dt <= 0)[0]) + 3} does not")
    ts = float(np.median(dt))
    if np.max(np.abs(dt - ts)) > 1e-6 * max(ts, 1e-12) + 1e-9:
        raise DataError(key, f"time column t is not uniformly sampled (steps from {dt.min():g} to {dt.max():g} s)")
    return ts


def write_csv(path: Path, columns: Mapping[str, np.ndarray], digits: int | None = None) -> Path:
    """A CSV with ``digits`` significant digits (None: each value's shortest form that reads back
    exactly, as recorded data; a third faster than 17 digits), written to a temporary name and
    renamed: complete or absent."""
    import pandas as pd

    with atomic(path) as tmp:
        pd.DataFrame({k: np.asarray(v) for k, v in columns.items()}).to_csv(
            tmp, index=False, float_format=None if digits is None else f"%.{digits}g")
    return path


@contextmanager
def atomic(path: Path) -> Iterator[Path]:
    """A temporary name to write ``path`` under, renamed over it when the block ends: the file is
    complete or absent (a full disk leaves no half file and no temporary one)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def store_once(src: Path, dest: Path) -> None:
    """``src`` (a file, or a folder's files) at ``dest`` as hard links, or copies where ``dest`` is on
    another file system; whatever was at ``dest`` (a symbolic link of an older store) is replaced."""
    if dest.is_symlink() or dest.is_file():
        dest.unlink()
    if src.is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        for f in sorted(src.iterdir()):
            store_once(f, dest / f.name)
        return
    dest.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dest)
    except OSError:  # (another file system, or one without hard links)
        shutil.copy2(src, dest)


def repair_links(artifacts: Path) -> int:
    """Replace the symbolic links an older version left in the embedded store's ``artifacts`` folder
    by hard links (copies across file systems) of their targets; a link whose target is gone is
    removed. The number replaced or removed."""
    count = 0
    for link in [p for p in artifacts.rglob("*") if p.is_symlink()]:
        target = Path(os.readlink(link))
        target = target if target.is_absolute() else (link.parent / target)
        link.unlink()
        if target.exists():
            store_once(target, link)
        count += 1
    return count
