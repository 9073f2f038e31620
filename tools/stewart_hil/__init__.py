"""stewart-hil: CLI and tools of the Stewart-Gough HIL rig."""

# The package's version: pyproject.toml reads it from here (`dynamic = ["version"]`), and it
# equals CMake's project(VERSION) (tests/python/test_cli.py checks both). A constant, not
# importlib.metadata: that import and its search of site-packages cost seconds in the test guest
# for every stewart-hil process.
__version__ = "0.1.0"
