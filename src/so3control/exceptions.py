"""The error types of bad input: ``InputError`` (the CLI turns it, and only it, into one line and
exit code 2) and ``InputWarning``. This module imports nothing of the package, so every module can
raise them; the checks that raise them are ``so3control.validate``.
"""

from __future__ import annotations

import warnings


class InputError(ValueError):
    """Bad input: the message names the field and the fix."""


class InputWarning(UserWarning):
    """Input that is allowed but outside what the theory covers."""


def warn(message: str) -> None:
    warnings.warn(message, InputWarning, stacklevel=3)
