"""The one exception family of lipcal.

Every error a user can cause is a :class:`LipcalError`. Its message is one line
that names the problem and says what to do next; subclasses carry the
diagnostic that a program may want to inspect (the field of a profile, the
frames searched, the autocorrelation time of a chain).

The command line turns a :class:`LipcalError` into one line on stderr and exit
status 2; anything else is an internal fault (exit status 1).

Examples
--------
>>> from lipcal.errors import ProfileError
>>> err = ProfileError("must be in (0, 1), got 1.2", field="regions.upper_lip.xi.mean")
>>> str(err)
'profile field regions.upper_lip.xi.mean: must be in (0, 1), got 1.2'
>>> isinstance(err, LipcalError)
True
"""

from __future__ import annotations

__all__ = [
    "LipcalError",
    "ParameterError",
    "ModelDomainError",
    "OutOfRangeError",
    "ProfileError",
    "VideoError",
    "NoAudioError",
    "NoFaceFoundError",
    "ExposureError",
    "TrackingLostError",
    "ModelFileError",
    "TextError",
    "NotEnoughDataError",
    "ConvergenceError",
    "NotFittedError",
]


class LipcalError(Exception):
    """Base class of every error that a user's input can cause."""


class ParameterError(LipcalError, ValueError):
    """A parameter is missing, of the wrong kind or outside its meaningful range."""


class ModelDomainError(ParameterError):
    """A request the lip model has no solution for (e.g. a speed beyond eq. 12's limit).

    Parameters
    ----------
    message : str
        What was asked and why it has no solution.
    limit : float, optional
        The bound that was crossed, in the units of the request.
    """

    def __init__(self, message: str, *, limit: float | None = None):
        super().__init__(message)
        self.limit = limit


class OutOfRangeError(ParameterError):
    """A speech rate outside the range in which a force-rate fit is valid.

    Parameters
    ----------
    message : str
        What was asked.
    rate : float
        The rate asked for (syllables per minute).
    valid_range : tuple of float
        The range ``(R1, R3)`` of the fit.
    """

    def __init__(self, message: str, *, rate: float, valid_range: tuple[float, float]):
        super().__init__(message)
        self.rate = rate
        self.valid_range = valid_range


class ProfileError(LipcalError):
    """A speaker profile that cannot be read, or is not valid.

    Parameters
    ----------
    message : str
        What is wrong.
    field : str, optional
        Dotted path of the offending field (``regions.upper_lip.xi.mean``).
    """

    def __init__(self, message: str, *, field: str | None = None):
        self.field = field
        self.reason = message
        super().__init__(f"profile field {field}: {message}" if field else message)


class VideoError(LipcalError):
    """A file that is not a readable video (or audio), or is damaged."""


class NoAudioError(LipcalError):
    """A file without an audio track where the speech rate was to come from the audio."""


class NoFaceFoundError(LipcalError):
    """No face, or no lips, in the frames searched.

    Parameters
    ----------
    message : str
        What was searched.
    frames : tuple of int
        The frame indices that were searched.
    """

    def __init__(self, message: str, *, frames: tuple[int, ...] = ()):
        super().__init__(message)
        self.frames = tuple(frames)


class ExposureError(NoFaceFoundError):
    """A picture too dark or too blown out for the lips to be found in it.

    A :class:`NoFaceFoundError` (no lips that can be trusted), carrying the measurement.

    Parameters
    ----------
    message : str
        What was measured, the bound, and what to do.
    measure : str
        ``"grey_span"`` (grey levels around the mouth) or ``"clipped"`` (fraction clipped to white).
    value, limit : float
        The measured value and the bound it crossed.
    frames : tuple of int
        The frame indices that were searched.
    """

    def __init__(self, message: str, *, measure: str, value: float, limit: float, frames: tuple[int, ...] = ()):
        super().__init__(message, frames=frames)
        self.measure = measure
        self.value = value
        self.limit = limit


class TrackingLostError(LipcalError):
    """Tracking confidence stayed too low for too much of the video."""


class ModelFileError(LipcalError):
    """A model file that lipcal needs is missing or unreadable (the message names the package to reinstall).

    Parameters
    ----------
    message : str
        Which file, and what to reinstall.
    path : Path or None
        The file, where one is known.
    """

    def __init__(self, message: str, *, path=None):
        super().__init__(message)
        self.path = path


class TextError(ParameterError):
    """Text the Mandarin front end cannot turn into syllables."""


class NotEnoughDataError(LipcalError):
    """Too few gestures, rates or frames to fit what was asked.

    Parameters
    ----------
    message : str
        What was found and what is needed.
    found, needed : int
        Counts.
    """

    def __init__(self, message: str, *, found: int | None = None, needed: int | None = None):
        super().__init__(message)
        self.found = found
        self.needed = needed


class ConvergenceError(LipcalError):
    """An MCMC run that did not converge; carries the autocorrelation times.

    Parameters
    ----------
    message : str
        What failed and what to try.
    tau : array_like, optional
        Integrated autocorrelation time of each parameter (steps).
    """

    def __init__(self, message: str, *, tau=None):
        super().__init__(message)
        self.tau = tau


class NotFittedError(LipcalError, AttributeError):
    """An estimator used before ``fit``."""
