"""Errors raised for bad user input (data files, actions, checkpoints)."""


class DataFileError(ValueError):
    """A data file (species, scene, dataset, checkpoint) is invalid.

    The message always names the file, the field and what is allowed, so that the user
    can fix the file without reading the source.
    """

    def __init__(self, path, field, problem):
        self.path = str(path)
        self.field = field
        self.problem = problem
        where = f"{self.path}: field '{field}'" if field else self.path
        super().__init__(f"{where}: {problem}")
