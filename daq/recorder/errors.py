"""Exceptions of the recorder.

::

    RecorderError
     └── ArchiveError(OSError)   an archive folder or file that cannot be written
"""

from __future__ import annotations


class RecorderError(Exception):
    """Base of every error raised by the recorder."""


class ArchiveError(RecorderError, OSError):
    """An archive folder or file cannot be created or written; the message names it."""
