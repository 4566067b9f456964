"""The error raised for a file that cannot be used; its message names the file and the field."""


class FileFormatError(ValueError):
    def __init__(self, path: object, field: str, problem: str) -> None:
        super().__init__(f"{path}: {field}: {problem}")
        self.path, self.field, self.problem = str(path), field, problem
