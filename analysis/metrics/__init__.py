"""Pure run metrics on pandas objects (docs/design.md section 4). SI units: m, m/s, s, N.

Input convention: every signal is a ``pandas.Series`` of float values indexed by time in
seconds (float, strictly increasing). Signals passed to one function must share the same
index values (no implicit alignment), and must be finite where they are used. Tables are
DataFrames with the wire field names (``seq``, ``stamp_ns`` for samples; ``host_ns, kind,
code, count, value, detail`` for events). Errors: see :mod:`.errors`.
"""

from .band import ErrorBand, error_band
from .dead_zone import DeadZoneLag, Passage, dead_zone_lag
from .errors import EmptyWindowError, MetricsError, MisalignedInputError, NonFiniteInputError
from .friction_estimate import FrictionEstimate, friction_estimation
from .health import EventCounts, SampleGaps, event_counts, sample_gaps
from .reversal import Reversal, ReversalDwell, reversal_dwell
from .sliding import Sliding, sliding_quality
from .summary import summarise, summarise_friction_estimate, summarise_health
from .velocity import estimate_velocity

__all__ = [
    "ErrorBand", "error_band", "DeadZoneLag", "Passage", "dead_zone_lag", "EmptyWindowError",
    "MetricsError", "MisalignedInputError", "NonFiniteInputError", "EventCounts", "SampleGaps",
    "event_counts", "sample_gaps", "Reversal", "ReversalDwell", "reversal_dwell", "summarise",
    "summarise_health", "estimate_velocity", "Sliding", "sliding_quality", "FrictionEstimate", "friction_estimation",
    "summarise_friction_estimate",
]
