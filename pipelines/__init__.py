"""End-to-end pipelines (identify, compare, diagnose, report, export) and the ``oma`` CLI.

Importing this package loads nothing heavy: ``oma --help`` starts from here.
"""

from __future__ import annotations


def __getattr__(name: str) -> str:
    # the version is looked up on first use: importlib.metadata alone costs ~30 ms at start-up
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("ropeway-oma")
        except PackageNotFoundError:  # running from a source tree that is not installed
            value = "0.0.0+unknown"
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module 'pipelines' has no attribute {name!r}")
