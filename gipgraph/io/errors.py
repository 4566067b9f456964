"""The error raised for a file that cannot be used; its message names the file and the field."""


class FileFormatError(ValueError):
    def __init__(self, path: object, field: str, problem: str) -> None:
        super().__init__(f"{path}: {field}: {problem}")
        self.path, self.field, self.problem = str(path), field, problem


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
