"""What the live pages' servers share (:mod:`render.client`, :mod:`render.web`): ports on
localhost, and a loop that takes a page's going quietly."""

from __future__ import annotations

import socket


def quiet_resets(loop) -> None:
    """A live page that goes while a frame is on its way is no error: ``loop``'s exception
    handler drops connection resets (aiohttp's and wslink's tasks raise them unretrieved) and
    reports everything else as before."""
    def handler(loop, context):
        if not isinstance(context.get("exception"), ConnectionError):
            loop.default_exception_handler(context)

    loop.set_exception_handler(handler)


def free_port() -> int:
    """A port free on localhost now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def port_free(port: int) -> bool:
    """Whether nothing listens on ``port`` of localhost.

    >>> port_free(free_port())
    True
    """
    with socket.socket() as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True
