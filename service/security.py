"""Optional API keys and job ownership.

With ``DROPPERLIFE_API_KEYS`` set, every POST and DELETE (work submitted, computed or cancelled)
needs a key in the ``X-API-Key`` header (none: 401; a wrong one: 403). Each key has a name
(``name=secret`` entries; a bare secret is named ``key-<n>`` by its place in the list): a job
remembers the name of the key that submitted it, and only that key, or one of
``DROPPERLIFE_ADMIN_KEYS``, may cancel or purge it (403 otherwise). Reads, ``/health`` and the
docs stay open unless ``DROPPERLIFE_PROTECT_READS`` is true. Keys are compared in constant time
and never logged (only their names are stored).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import re
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Security
from fastapi.security import APIKeyHeader

from .deps import SettingsDep
from .settings import Settings

api_key_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="Needed when the service has keys")


@dataclass(frozen=True)
class Caller:
    """Who called: the key's name (None when the service has no keys) and whether it is an admin."""

    name: str | None
    admin: bool = False


KEY_NAME = re.compile(r"[A-Za-z0-9_.-]{1,64}")
"""What the part before an entry's first ``=`` must be for the entry to be ``name=secret``."""


def _given_name(entry: str) -> tuple[str, str] | None:
    """(name, what follows its ``=``) of an entry whose part before its first ``=`` is a plain
    name; None for any other entry (a bare secret)."""
    name, sep, secret = entry.strip().partition("=")
    return (name.strip(), secret.strip()) if sep and KEY_NAME.fullmatch(name.strip()) else None


def named_keys(entries: list[str], prefix: str = "key") -> list[tuple[str, str]]:
    """(name, secret) of each ``name=secret`` or bare ``secret`` entry (named ``key-`` and the
    first 8 hex digits of its SHA-256). An entry is
    ``name=secret`` when the part before its first ``=`` is a plain name and the part after it
    is more than ``=`` padding; otherwise it is a bare secret (a base64 key ends in ``=``
    padding: ``Zm9vYmFy==`` is one secret, not the name ``Zm9vYmFy`` with the secret ``=``)."""
    out = []
    for entry in entries:
        text = entry.strip()
        given = _given_name(text)
        if given is not None and given[1].strip("="):
            out.append(given)
        else:  # named by its digest, not its place: removing another key leaves it (and its jobs) its own
            out.append((f"{prefix}-{hashlib.sha256(text.encode()).hexdigest()[:8]}", text))
    return out


def empty_secret_names(entries: list[str]) -> list[str]:
    """The names of ``name=`` entries whose secret is empty (``alice=`` would be the bare secret
    'alice=', a key anyone can guess)."""
    out = []
    for entry in entries:
        given = _given_name(entry)
        if given is not None and not given[1].strip("=") and not _is_base64_key(entry.strip()):
            out.append(given[0])
    return out


DIGEST_NAME = re.compile(r"(key|admin)-[0-9a-f]{8}")
"""The form of a bare secret's name: refused as a given name (it could take another key's jobs)."""


def digest_like_names(entries: list[str]) -> list[str]:
    """The names given (``name=secret``) in the form of a bare secret's."""
    given = [_given_name(entry) for entry in entries]
    return [g[0] for g in given if g is not None and g[1].strip("=") and DIGEST_NAME.fullmatch(g[0])]


MIN_BASE64_KEY_CHARS = 16
"""A padded base64 entry this long reads as a bare secret, a shorter one as a name without a
secret: 'ops=' is valid base64 too, and was a key anyone could guess."""


def _is_base64_key(text: str) -> bool:
    """A padded base64 key ('YWJjZGVmZ2hpams=' is a secret; 'alice=' and 'ops=' are names)."""
    try:
        base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        return False
    return len(text) % 4 == 0 and len(text) >= MIN_BASE64_KEY_CHARS


def identify(settings: Settings, key: str | None) -> Caller:
    """The caller of a request with ``key``; 401 without one, 403 for one that is not valid."""
    if not settings.api_keys and not settings.admin_keys:
        return Caller(None)
    if key is None:
        raise HTTPException(
            401, detail="this call needs an API key (header X-API-Key)", headers={"WWW-Authenticate": "ApiKey"}
        )
    given = key.encode()
    found: Caller | None = None
    for admin, entries, prefix in ((False, settings.api_keys, "key"), (True, settings.admin_keys, "admin")):
        for name, secret in named_keys(entries, prefix):
            if hmac.compare_digest(given, secret.encode()) and found is None:  # compare every key: constant time
                found = Caller(name, admin)
    if found is None:
        raise HTTPException(403, detail="the API key is not valid")
    return found


def require_api_key(settings: SettingsDep, key: Annotated[str | None, Security(api_key_header)]) -> Caller:
    return identify(settings, key)


def require_read_key(settings: SettingsDep, key: Annotated[str | None, Security(api_key_header)]) -> Caller:
    """Reads need a key only with DROPPERLIFE_PROTECT_READS."""
    return identify(settings, key) if settings.protect_reads else Caller(None)


def may_change(caller: Caller, owner: str | None) -> bool:
    """Cancel and purge: the job's own key, an admin key, or anyone without keys."""
    return caller.name is None or caller.admin or owner is None or caller.name == owner


MutatingGuard = Depends(require_api_key)
ReadGuard = Depends(require_read_key)
CallerDep = Annotated[Caller, Depends(require_api_key)]
