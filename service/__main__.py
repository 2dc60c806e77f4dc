"""``python -m service``: start the HTTP service with the settings from the environment
(``DROPPERLIFE_*``, docs/deploy.md). A setting that cannot be read, or a data directory that
cannot be made, ends it at once with one line per problem naming the variable (exit 2)."""

from __future__ import annotations

import sys

import uvicorn
from pydantic import ValidationError

from .app import create_app
from .logs import configure, logging_config
from .settings import ENV_PREFIX, Settings, get_settings


def settings_or_exit() -> Settings:
    """The settings, or exit 2 saying which variables are wrong (without their values: keys)."""
    try:
        return get_settings()
    except ValidationError as exc:
        for e in exc.errors(include_url=False, include_input=False):
            field = ".".join(str(p) for p in e["loc"]) if e["loc"] else "settings"
            name = f"{ENV_PREFIX}{field.upper()}" if e["loc"] else "settings"
            print(f"{name}: {e['msg'].removeprefix('Value error, ')}", file=sys.stderr)
        raise SystemExit(2) from None


def main() -> None:
    if len(sys.argv) > 1:
        print(
            "usage: python -m service (no arguments: the settings are environment variables DROPPERLIFE_*, "
            "listed in docs/deploy.md, e.g. DROPPERLIFE_PORT=8000)",
            file=sys.stderr,
        )
        raise SystemExit(0 if sys.argv[1] in ("-h", "--help") else 2)
    settings = settings_or_exit()
    configure(settings.log_level)
    try:
        app = create_app(settings)
    except OSError as exc:  # the data directory or its database cannot be made
        print(f"{ENV_PREFIX}DATA_DIR: cannot be used ({exc})", file=sys.stderr)
        raise SystemExit(2) from None
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_config=logging_config(settings.log_level),
        access_log=False,  # the app logs every request once, as JSON with its request id
    )


if __name__ == "__main__":
    main()
