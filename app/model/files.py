"""Which URDF to show for a leg file, and how antleg's joint names map onto it.

Three cases, in this order:

1. The leg file has a `[urdf]` section: the user's own URDF (a CAD export), checked here so that
   a wrong path or joint name is one clear line, not a broken scene.
2. The leg file is the built-in default: the URDF shipped in the package (`app.urdf`).
3. Any other leg file: a URDF generated into a cache folder named by the leg file's digest,
   `$XDG_CACHE_HOME/antleg/<digest>/` (`~/.cache/antleg/<digest>/` by default), regenerated
   whenever the cached URDF differs from what this version of antleg would write.
"""

from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from app.kinematics import Leg
from app.kinematics.joints import JOINT_NAMES
from app.legfile import LegFile, LegFileError, load_leg
from app.model.urdf import FOOT_LINK, URDF_NAME, urdf_text, write_model

__all__ = ["ModelError", "ModelFiles", "default_cache_dir", "packaged_urdf", "resolve_urdf"]


class ModelError(LegFileError):
    """The model a leg file asks for cannot be used (one line: the file and the problem)."""


@dataclasses.dataclass(frozen=True)
class ModelFiles:
    """The URDF to display and how to drive it."""

    urdf: Path
    joints: Mapping[str, str]
    """antleg joint name (see `app.kinematics.joints.JOINT_NAMES`) → joint name in `urdf`."""
    foot_link: str
    """The link whose origin is the foot point."""
    generated: bool
    """True for antleg's own URDF (with its loop-closure frames), False for a user's."""

    def configuration(self, positions: Mapping[str, float]) -> dict[str, float]:
        """antleg joint values → `{name in urdf: value}` for the joints this URDF has.

        The result suits `yourdfpy.URDF.update_cfg` (which also accepts a dict).

        Example:
            >>> files = resolve_urdf(load_leg())
            >>> files.configuration({"knee": 0.1, "input_1": 0.2})
            {'knee': 0.1, 'input_1': 0.2}
        """
        return {self.joints[name]: value for name, value in positions.items() if name in self.joints}


def packaged_urdf() -> Path:
    """The URDF shipped in the package: the built-in default leg's (`app.urdf`)."""
    return Path(str(resources.files("app.urdf").joinpath(URDF_NAME)))


def default_cache_dir() -> Path:
    """`$XDG_CACHE_HOME/antleg`, or `~/.cache/antleg` when that is unset or not absolute."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    root = Path(base) if base and Path(base).is_absolute() else Path.home() / ".cache"
    return root / "antleg"


def resolve_urdf(spec: LegFile, *, cache_dir: str | os.PathLike[str] | None = None) -> ModelFiles:
    """The URDF to display for `spec`, generating it into the cache when needed.

    Args:
        spec: the leg file.
        cache_dir: where generated models go (default `default_cache_dir()`); each leg file
            gets the folder `<cache_dir>/<digest>/` holding `urdf/` and `assets/`.

    Raises:
        ModelError: the `[urdf]` file is missing or not a URDF, a joint or link it names is not
            in it, or the cache cannot be written. It is a `LegFileError`.

    Example:
        >>> files = resolve_urdf(load_leg())
        >>> files.urdf == packaged_urdf(), files.foot_link, files.joints["knee"]
        (True, 'foot', 'knee')
    """
    if spec.urdf is not None:
        return _user_urdf(spec)
    own = {name: name for name in JOINT_NAMES}
    packaged = packaged_urdf()
    if spec.digest == load_leg().digest and packaged.is_file():
        return ModelFiles(urdf=packaged, joints=own, foot_link=FOOT_LINK, generated=True)
    root = (default_cache_dir() if cache_dir is None else Path(cache_dir)) / spec.digest
    urdf = root / "urdf" / URDF_NAME
    leg = Leg(spec)
    try:
        fresh = urdf.is_file() and urdf.read_text(encoding="utf-8") == urdf_text(leg)
        if not fresh:
            write_model(leg, root)
    except OSError as exc:
        raise ModelError(f"{spec.source}: cannot write the model to {root}: {exc.strerror or exc}") from None
    return ModelFiles(urdf=urdf, joints=own, foot_link=FOOT_LINK, generated=True)


def _user_urdf(spec: LegFile) -> ModelFiles:
    assert spec.urdf is not None
    path = spec.urdf_path()
    assert path is not None
    where = f"{spec.source}: [urdf]"
    if not path.is_file():
        raise ModelError(f"{where} path: no such file {path}")
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ModelError(f"{where} path: {path} is not readable XML: {exc}") from None
    if root.tag != "robot":
        raise ModelError(f"{where} path: {path} is not a URDF (its root element is <{root.tag}>)")
    theirs = {j.get("name") for j in root.iter("joint")}
    links = {k.get("name") for k in root.iter("link")}
    for ours, name in spec.urdf.joints.items():
        if ours not in JOINT_NAMES:
            raise ModelError(
                f"{where} joints: `{ours}` is not an antleg joint (they are {', '.join(JOINT_NAMES)})"
            )
        if name not in theirs:
            raise ModelError(f'{where} joints: {ours} = "{name}", but {path.name} has no joint "{name}"')
    if spec.urdf.foot_link not in links:
        raise ModelError(f'{where} foot_link: {path.name} has no link "{spec.urdf.foot_link}"')
    # Names not mapped are taken as they are, where the user's URDF has them.
    joints = {name: name for name in JOINT_NAMES if name in theirs}
    joints.update(spec.urdf.joints)
    return ModelFiles(urdf=path, joints=joints, foot_link=spec.urdf.foot_link, generated=False)
