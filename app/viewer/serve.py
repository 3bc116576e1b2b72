"""Start the app on a viser server: model files, server, optional hardware at start."""

from __future__ import annotations

import viser

from app.kinematics import Leg
from app.model import resolve_urdf
from app.viewer.app import LegApp
from app.viewer.controller import Policy

__all__ = ["start"]


def start(
    leg: Leg,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    policy: Policy = "manual",
    serial: str | None = None,
    protocol: str = "native",
    compute_workspace: bool = True,
) -> LegApp:
    """Build the app on a new server and return it (already serving).

    Raises:
        LegFileError: the leg file's model cannot be used (one line).
    """
    model = resolve_urdf(leg.spec)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    app = LegApp(server, leg, model, policy=policy, compute_workspace=compute_workspace)
    if serial is not None:
        try:
            app.connect_hardware(serial, protocol=protocol)
        except Exception:
            app.close()
            raise
    return app
