"""Start the app on a viser server: model files, server, optional hardware at start."""

from __future__ import annotations

import viser

from app.hardware.bridge import Bridge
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
        HardwareError: `serial` cannot be opened (one line).
    """
    model = resolve_urdf(leg.spec)
    bridge = Bridge(leg)
    if serial is not None:
        # Before the server exists: a wrong port is one line, not a half-started app.
        try:
            bridge.connect(serial, protocol=protocol)
        except Exception:
            bridge.close()
            raise
    server = viser.ViserServer(host=host, port=port, verbose=False)
    return LegApp(server, leg, model, policy=policy, compute_workspace=compute_workspace, bridge=bridge)
