"""Start the Study view on a guarded server (the same access rules as the leg's and hexapod's apps)."""

from __future__ import annotations

from app.viewer.listen import Listener
from app.viewer.study.app import StudyView
from app.viewer.study.data import StudyData
from app.viewer.tokens import NoToken

__all__ = ["start"]


def start(
    data: StudyData,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    any_port: bool = False,
    allow_origins: tuple[str, ...] = (),
    token: str | NoToken | None = None,
) -> StudyView:
    """The view of `data` on a new server, serving; `view.server.url()` says where (with the token).

    Raises:
        AccessError: a bad `allow_origins` entry or `token` (one line).
        PortBusyError: `port` is taken and `any_port` is False (one line).
        OSError: `host` is not an address of this machine.
    """
    listener = Listener.check(host, port, any_port=any_port, allow_origins=allow_origins, token=token)
    server = listener.open()
    try:
        return StudyView(server, data)
    except Exception:
        server.stop()
        raise
