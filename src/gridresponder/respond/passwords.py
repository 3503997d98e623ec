"""Password policy for operator accounts (checked when a password is set, never at login).

A password must be 8 to 1024 characters, not whitespace only, not the user name (ignoring
case and surrounding blanks) and not one of the commonest passwords (the package data file
``common_passwords.txt``, compared case-insensitively).
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

from gridresponder.errors import InputError

#: Fewest characters a password may have.
MIN_PASSWORD_CHARS = 8
#: Most characters a password may have (the HMI's JSON login accepts no longer one).
MAX_PASSWORD_CHARS = 1024


@lru_cache(maxsize=1)
def common_passwords() -> frozenset[str]:
    """The refused common passwords, lower-cased (read once from the package data)."""
    text = resources.files("gridresponder.respond").joinpath("common_passwords.txt").read_text()
    return frozenset(
        line.strip().lower() for line in text.splitlines() if line.strip() and line[0] != "#"
    )


def check_password(password: str, user: str) -> None:
    """Refuse a password that breaks the policy.

    Args:
        password: the new password.
        user: the operator it is for.

    Raises:
        InputError: one line naming the broken rule.
    """
    if len(password) < MIN_PASSWORD_CHARS:
        raise InputError(f"password must be at least {MIN_PASSWORD_CHARS} characters")
    if len(password) > MAX_PASSWORD_CHARS:
        raise InputError(f"password must be at most {MAX_PASSWORD_CHARS} characters")
    if not password.strip():
        raise InputError("password must not be only whitespace")
    if password.strip().casefold() == user.strip().casefold():
        raise InputError("password must not be the user name")
    if password.strip().lower() in common_passwords():
        raise InputError("password is one of the commonest passwords; choose another")
