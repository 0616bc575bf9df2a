"""End-to-end pipelines (identify, compare, diagnose, report) and the ``oma`` CLI."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ropeway-oma")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
