"""valvebench acquisition: the CAN bus ⇄ zenoh service, the wire contract, the simulated bench."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("valvebench")  # pyproject.toml's, the one place it is written
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"
