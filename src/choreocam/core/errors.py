"""The one error hierarchy of choreocam.

Every public boundary raises a subclass of :class:`ChoreocamError` whose message names the file,
the record or field, and what was expected. The command line turns any of them into a one-line
message on stderr and exit code 2.
"""

from __future__ import annotations

__all__ = [
    "ChoreocamError",
    "ConfigError",
    "FormatError",
    "MissingDependencyError",
    "UsageError",
    "WriteError",
]


class ChoreocamError(Exception):
    """Base class of every error choreocam raises on purpose."""


class FormatError(ChoreocamError, ValueError):
    """A file (or an in-memory record destined for a file) does not follow its format.

    The message names the file, the section and record index, and the byte offset (or line) where
    the problem was found, plus what was expected there.
    """


class ConfigError(ChoreocamError, ValueError):
    """A configuration value or a function argument is out of its allowed range."""


class UsageError(ChoreocamError, ValueError):
    """The caller asked for something impossible (missing input, output equal to input, ...)."""


class MissingDependencyError(ChoreocamError, ImportError):
    """An optional dependency is needed for this operation; the message says what to install."""


class WriteError(ChoreocamError, OSError):
    """An output could not be written (folder not writable, disk full, file size limit, ...).

    The message names the output file and the system's reason; nothing is left half-written.
    """

    def __str__(self) -> str:  # OSError's own __str__ would prefix an errno
        return str(self.args[0]) if self.args else ""
