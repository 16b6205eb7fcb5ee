"""The example programs, installed with the package as ``cosmos.programs`` (``*.cos``)."""
