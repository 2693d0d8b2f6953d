"""Exceptions of delta_studies: one family, under delta_bringup's (``BringupError``), so that
``delta_bringup.errors.USER_ERRORS`` prints them as one line (exit 2) at the command lines."""

from __future__ import annotations

from delta_bringup.errors import BringupError

__all__ = ["StudiesError", "StudyError"]


class StudiesError(BringupError):
    """Base class of every error raised by delta_studies (the engine, the studies)."""


class StudyError(StudiesError, ValueError):
    """A study or case asked for something out of range (names the field)."""
