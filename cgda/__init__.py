"""Continuous Goal-Directed Actions: learn an action from demonstrations, select them with DMF, execute it."""

# The one place of the version: pyproject.toml reads it (setuptools' dynamic version), `cgda --version` prints it.
__version__ = "0.1.0"
