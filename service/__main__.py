"""``python -m service``: start the HTTP service with the settings from the environment."""

from __future__ import annotations

import uvicorn

from .app import create_app
from .logs import configure, logging_config
from .settings import get_settings


def main() -> None:
    settings = get_settings()
    configure(settings.log_level)
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_config=logging_config(settings.log_level),
        access_log=False,  # the app logs every request once, as JSON with its request id
    )


if __name__ == "__main__":
    main()
