"""``valvebench monitor``: a read-only live terminal view of a bench over zenoh.

:mod:`.state` folds what arrives (samples, controller states, metrics, events, liveliness,
the daq status) into one :class:`~.state.MonitorState`; :mod:`.view` draws it with rich;
:mod:`.cli` owns the zenoh session, the link watch and the command line.
"""

from .state import MonitorState

__all__ = ["MonitorState"]
