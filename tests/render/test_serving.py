"""What the live pages' servers share: a loop that drops connection resets and nothing else,
and ports on localhost."""

import asyncio
import socket

from voxmodal.render.serving import free_port, port_free, quiet_resets


def test_the_loop_drops_connection_resets_and_reports_the_rest():
    loop = asyncio.new_event_loop()
    seen = []
    loop.default_exception_handler = seen.append        # what would be printed
    try:
        quiet_resets(loop)
        for exc in (ConnectionResetError("gone"), BrokenPipeError("gone"), ValueError("bug")):
            loop.call_exception_handler({"message": "task failed", "exception": exc})
        assert [type(c["exception"]) for c in seen] == [ValueError]
    finally:
        loop.close()


def test_a_port_in_use_is_not_free():
    port = free_port()
    assert port_free(port)
    with socket.socket() as held:
        held.bind(("127.0.0.1", port))
        held.listen()
        assert not port_free(port)
