"""IMU records: the KF-GINS text format and the gnssins binary format.

Both hold increments in the body frame (FRD) over the interval ending at each time stamp:
an (n, 7) array ``[t (GPS s), dtheta x y z (rad), dv x y z (m/s)]``.

* KF-GINS text: whitespace-separated, 7 columns, one sample per line.
* gnssins binary (``.npz``, numpy's uncompressed zip of ``.npy`` arrays): ``time_s`` (n,),
  ``dtheta_rad`` (n, 3), ``dv_mps`` (n, 3) and ``format`` = ``"gnssins-imu-1"``; loads
  7.2 M samples in well under a second where text takes tens of seconds.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io._util import atomic_file, check_increasing, parse_numeric_rows, read_lines

IMU_COLUMNS = 7
NPZ_FORMAT = "gnssins-imu-1"
_KFGINS_FMT = "%.6f" + " %.15e" * 6


def write_kfgins_imu(path: str | os.PathLike[str], imu: np.ndarray) -> None:
    """Writes an (n, 7) IMU array in the KF-GINS text format (lossless to 1e-15)."""
    imu = _check_imu_array(imu)
    with atomic_file(path) as tmp:
        np.savetxt(tmp, imu, fmt=_KFGINS_FMT)


def read_kfgins_imu(path: str | os.PathLike[str]) -> np.ndarray:
    """Reads a KF-GINS IMU text file into an (n, 7) array; blank lines and lines starting
    with ``#`` or ``%`` are skipped."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    try:
        data = np.loadtxt(p, comments=("#", "%"), ndmin=2, dtype=float)
    except (ValueError, UnicodeDecodeError):
        data = None  # locate the offending line below
    if data is None or data.shape[1] != IMU_COLUMNS or not np.all(np.isfinite(data)):
        rows = [
            (i + 1, s)
            for i, s in enumerate(read_lines(p))
            if s.strip() and not s.lstrip().startswith(("#", "%"))
        ]
        data = parse_numeric_rows(p, rows, IMU_COLUMNS)
        linenos = np.array([n for n, _ in rows])
    else:
        linenos = None
    if data.shape[0] < 2:
        raise FileFormatError(p, f"needs at least 2 samples, found {data.shape[0]}")
    if linenos is None and np.any(np.diff(data[:, 0]) <= 0):
        rows = [
            (i + 1, s)
            for i, s in enumerate(read_lines(p))
            if s.strip() and not s.lstrip().startswith(("#", "%"))
        ]
        linenos = np.array([n for n, _ in rows])
    check_increasing(p, data[:, 0], linenos)
    return data


def write_npz_imu(path: str | os.PathLike[str], imu: np.ndarray) -> None:
    """Writes an (n, 7) IMU array in the gnssins binary format."""
    imu = _check_imu_array(imu)
    with atomic_file(path) as tmp, open(tmp, "wb") as f:
        np.savez(
            f,
            format=np.array(NPZ_FORMAT),
            time_s=imu[:, 0],
            dtheta_rad=imu[:, 1:4],
            dv_mps=imu[:, 4:7],
        )


def read_npz_imu(path: str | os.PathLike[str]) -> np.ndarray:
    """Reads the gnssins binary IMU format into an (n, 7) array."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    try:
        with np.load(p, allow_pickle=False) as z:
            if "format" not in z or str(z["format"]) != NPZ_FORMAT:
                raise FileFormatError(p, f"not a {NPZ_FORMAT} file (missing or wrong 'format')")
            for key in ("time_s", "dtheta_rad", "dv_mps"):
                if key not in z:
                    raise FileFormatError(p, f"missing array {key!r}")
            t, dth, dv = z["time_s"], z["dtheta_rad"], z["dv_mps"]
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise FileFormatError(p, f"not a numpy .npz file ({e})") from None
    n = t.shape[0] if t.ndim == 1 else -1
    if n < 0 or dth.shape != (n, 3) or dv.shape != (n, 3):
        raise FileFormatError(
            p, f"inconsistent shapes: time {t.shape}, dtheta {dth.shape}, dv {dv.shape}"
        )
    imu = np.column_stack([t, dth, dv]).astype(float)
    bad = np.flatnonzero(~np.all(np.isfinite(imu), axis=1))
    if bad.size:
        raise FileFormatError(p, f"non-finite value in sample {int(bad[0])}")
    if n < 2:
        raise FileFormatError(p, f"needs at least 2 samples, found {n}")
    d = np.flatnonzero(np.diff(imu[:, 0]) <= 0)
    if d.size:
        raise FileFormatError(p, f"time does not increase at sample {int(d[0]) + 1}")
    return imu


def read_imu(path: str | os.PathLike[str]) -> np.ndarray:
    """Reads an IMU file, binary (``.npz``) or KF-GINS text by its content."""
    p = Path(path)
    if p.is_file() and zipfile.is_zipfile(p):
        return read_npz_imu(p)
    return read_kfgins_imu(p)


def _check_imu_array(imu: np.ndarray) -> np.ndarray:
    a = np.asarray(imu, dtype=float)
    if a.ndim != 2 or a.shape[1] != IMU_COLUMNS:
        raise ValueError(f"IMU array must have shape (n, 7), got {a.shape}")
    return a
