"""One root error for the project; `InputError` is what users cause and can fix (CLI exit 2, HTTP 4xx)."""

from __future__ import annotations


class EgosimError(Exception):
    """Root of every error egosim raises on purpose."""


class InputError(EgosimError):
    """Bad input or bad usage: the message names the problem and how to fix it (one line)."""

    http_status = 422

    def __init__(self, message: str, *, http_status: int | None = None) -> None:
        super().__init__(message)
        if http_status is not None:
            self.http_status = http_status


class UnsupportedFormatError(InputError):
    """The input's format is unknown or the file holds no keypoints (HTTP 415)."""

    http_status = 415


class PluginError(EgosimError):
    """An embodiment plugin could not be found, loaded or run."""
