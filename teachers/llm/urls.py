"""Credentials out of any text that quotes a URL: user info and secret query values."""

from __future__ import annotations

import re

#: ``scheme://user:password@`` (or ``user@``) in a URL.
_USERINFO = re.compile(r"(?P<scheme>\b[a-zA-Z][a-zA-Z0-9+.\-]*://)[^/\s@'\"]+@")
#: A query or fragment parameter whose name says it holds a secret.
_SECRET_PARAM = re.compile(
    r"(?P<name>[?&#;](?:[\w.\-]*(?:key|token|secret|password|passwd|pwd|auth|signature|sig|"
    r"credential|session)[\w.\-]*)=)[^&#\s'\"]+",
    re.IGNORECASE,
)


def redact_urls(text: str) -> str:
    """``text`` with the user info and secret-named query values of its URLs blanked."""
    text = _USERINFO.sub(r"\g<scheme>[redacted]@", text)
    return _SECRET_PARAM.sub(r"\g<name>[redacted]", text)
