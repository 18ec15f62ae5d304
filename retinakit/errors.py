"""The exceptions retinakit raises for problems a user can fix.

Every message is one line that names the file or option, what was expected and what was found.
The CLI prints it as it is and exits non-zero; it never shows a traceback for these.
"""

from __future__ import annotations


class RetinakitError(Exception):
    """Base class: a user-facing problem with one-line message."""


class ArtifactError(RetinakitError):
    """A file is missing, is not HDF5, is not a retinakit artifact, or is of the wrong kind."""


class ConfigError(RetinakitError, ValueError):
    """An option or config value is out of range or inconsistent with the inputs."""


class DamagedError(ArtifactError):
    """A dataset's stored bytes fail the checksum recorded when it was written (see
    :mod:`retinakit.integrity`)."""


class NonFiniteError(RetinakitError):
    """A result (an evaluation, a loss, an exported model's outputs) came out NaN or infinite."""
