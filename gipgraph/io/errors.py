"""The error raised for a file that cannot be used, its message naming the file and the field,
and the checks every reader of a file (sessions, GIP-DB, DIP-IMU) makes of its arrays."""

import numpy as np


class FileFormatError(ValueError):
    def __init__(self, path: object, field: str, problem: str) -> None:
        super().__init__(f"{path}: {field}: {problem}")
        self.path, self.field, self.problem = str(path), field, problem


def check_shape(path, name: str, x: np.ndarray, shape: tuple) -> None:
    """x has `shape` (None: any length on that axis), else FileFormatError naming path and name."""
    ok = x.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, x.shape))
    if not ok:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise FileFormatError(path, name, f"shape {tuple(x.shape)}, expected {want}")


def check_finite(path, name: str, x: np.ndarray) -> None:
    """x is numeric and holds no NaN or inf, else FileFormatError naming the first bad row."""
    if not np.issubdtype(x.dtype, np.number):
        raise FileFormatError(path, name, f"dtype {x.dtype} is not numeric")
    bad = ~np.isfinite(x)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise FileFormatError(path, name, f"NaN or inf at row {row}")


def open_h5(path, fmt: str, version: int):
    """Open an HDF5 file for reading and check its format/version attributes."""
    import h5py

    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise FileFormatError(path, "/", f"cannot open as HDF5 ({exc})") from None
    fmt_found, version_found = f.attrs.get("format"), f.attrs.get("version")
    if fmt_found == fmt and version_found is not None and int(version_found) == version:
        return f
    f.close()
    if fmt_found != fmt:
        raise FileFormatError(path, "/ attrs format", f"is {fmt_found!r}, expected {fmt!r}")
    raise FileFormatError(path, "/ attrs version", f"is {version_found!r}, expected {version}")
