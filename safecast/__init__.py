"""SafeCast: risk-responsive motion forecasting (RSS safety graphs, uncertainty-aware GAT with
GUF, LSTM temporal encoder, attention fusion, maneuver GMM decoder) as a Lightning framework."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("safecast")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "unknown"
