"""Errors that the commands report as one line on stderr with exit status 2."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: a file that cannot be read, a wrong size, NaN values, a bad table.

    The message names the file or argument and what is wrong, in one line.
    """


class DeviceError(RuntimeError):
    """No usable OpenCL platform or device (the message says how to install one)."""
