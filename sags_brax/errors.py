"""The one base class of the errors a user's input can cause.

Every check of user input in sags_brax raises ``InputError`` (or a subclass): the CLI
prints those as one line, ``sags-brax: error: ...``, and lets anything else (an internal
bug) surface with its traceback.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: the message names the bad value and what is allowed."""
