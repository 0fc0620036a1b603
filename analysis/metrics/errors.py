"""Errors raised by the metrics::

    ValueError
     └── MetricsError            bad input to a metric
          ├── EmptyWindowError    no samples to analyse
          ├── MisalignedInputError  series do not share one strictly increasing time index
          └── NonFiniteInputError   NaN or ±Inf in a signal (says how many and where)
"""

from __future__ import annotations


class MetricsError(ValueError):
    """A metric cannot be computed from its input."""


class EmptyWindowError(MetricsError):
    """The analysis window holds no samples."""


class MisalignedInputError(MetricsError):
    """The series are not on one common, strictly increasing time index (s)."""


class NonFiniteInputError(MetricsError):
    """A signal holds NaN or ±Inf samples."""
