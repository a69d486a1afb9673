"""The project's version: the same as pyproject.toml's (the tests compare them)."""
__version__ = "0.1.0"
