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

import hmac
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


def named_keys(entries: list[str], prefix: str = "key") -> list[tuple[str, str]]:
    """(name, secret) of each ``name=secret`` or bare ``secret`` entry."""
    out = []
    for i, entry in enumerate(entries, start=1):
        name, sep, secret = entry.partition("=")
        out.append((name.strip(), secret.strip()) if sep else (f"{prefix}-{i}", entry.strip()))
    return out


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
