"""The robot file: one TOML file describes a body of six legs.

It names the body, gives each leg's mount on the body (position, yaw, mirrored or not), each
leg's leg file (one shared, or one per leg; paths relative to the robot file), the masses, the
standing pose, and how the 24 servo channels map onto boards: six 4-channel native boards on
six ports, or one 24-channel Pololu Maestro or 32-channel SSC-32 with a channel offset per leg.
Values on disk are millimetres, degrees and grams; `app.hexapod.Robot` converts them to SI once.

The six legs come in a fixed order, which the gait tables rely on: 1 front right, 2 middle
right, 3 rear right, 4 rear left, 5 middle left, 6 front left.

Example:
    >>> spec = load_robot()                     # the built-in default robot
    >>> len(spec.leg), spec.leg[0].name, spec.boards.protocol
    (6, 'front right', 'native')
"""

from __future__ import annotations

import math
import re
from importlib import resources
from pathlib import Path

import msgspec

from app.legfile import MAESTRO_MODEL_CHANNELS, MAX_BYTES, LegFile, LegFileError, check_name, load_leg
from app.textfile import TextFileError, read_text, shown
from app.tomlfile import decode_toml

__all__ = [
    "BOARD_CHANNELS",
    "LEG_NAMES",
    "Boards",
    "Body",
    "LegMount",
    "RobotFile",
    "RobotFileError",
    "Stance",
    "default_robot_path",
    "load_robot",
    "parse_robot",
    "with_leg",
    "with_leg_file",
]

BOARD_CHANNELS: dict[str, int] = {"native": 4, "maestro": 24, "ssc32": 32}
"""Channels per board for each protocol: a native board per leg, or one board for all legs."""

LEG_NAMES = ("front right", "middle right", "rear right", "rear left", "middle left", "front left")
"""The position of legs 1..6, in the order the robot file lists them."""

_MAX_MM = 1000.0
MIN_HIP_GAP_MM = 1.0
"""Two legs' hips closer than this share one place: refused."""
"""No dimension of a robot built from these legs comes near a metre: a larger one is a typo."""


class RobotFileError(LegFileError):
    """A robot file that cannot be used; the message names the file, the key and the problem.

    It is a `LegFileError`, so the command line reports both the same way.
    """


def _finite_in(value: float, key: str, lo: float, hi: float, *, open_lo: bool = False) -> None:
    ok = math.isfinite(value) and (lo < value if open_lo else lo <= value) and value <= hi
    if not ok:
        bracket = "(" if open_lo else "["
        raise ValueError(f"`{key}` must be a finite number in {bracket}{lo:g}, {hi:g}], got {value}")


def _vector_in(values: tuple[float, ...], key: str, bound: float) -> None:
    for v in values:
        _finite_in(v, key, -bound, bound)


class Body(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """The body without its legs: mass, centre of mass and length."""

    mass_g: float = 10.0
    """Everything but the six legs (frame, electronics, battery)."""
    com_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The body's centre of mass in the body frame."""
    length_mm: float | None = None
    """For speeds in body lengths per second; omitted: the mounts' extent along x."""

    def __post_init__(self) -> None:
        _finite_in(self.mass_g, "mass_g", 0.0, 1e5)
        _vector_in(self.com_mm, "com_mm", _MAX_MM)
        if self.length_mm is not None:
            _finite_in(self.length_mm, "length_mm", 0.0, _MAX_MM, open_lo=True)


class Stance(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """The standing pose: body height and where each foot stands in its own leg frame."""

    height_mm: float = 42.0
    """Height of the body origin above the ground."""
    foot_mm: tuple[float, float] = (12.0, 0.0)
    """(x, y) of every standing foot in its leg frame (a leg's `stance_foot_mm` overrides it)."""

    def __post_init__(self) -> None:
        _finite_in(self.height_mm, "height_mm", 0.0, _MAX_MM, open_lo=True)
        _vector_in(self.foot_mm, "foot_mm", _MAX_MM)


class Boards(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Where the 24 channels go.

    `native`: one 4-channel native board per leg, each on the leg's `port`.
    `maestro` (24 channels) or `ssc32` (32): one board on `port` for all legs; leg k's
    channel c goes to board channel `channel_offset + controller_channel` of its leg file.
    """

    protocol: str = "native"
    port: str = ""
    """The one board's port (maestro, ssc32); empty: given on the command line."""

    def __post_init__(self) -> None:
        if self.port:
            check_name(self.port, "`port`")
        if self.protocol not in BOARD_CHANNELS:
            names = ", ".join(BOARD_CHANNELS)
            raise ValueError(f"`protocol` must be one of {names}, got {self.protocol!r}")
        if self.protocol == "native" and self.port:
            raise ValueError("`port` belongs to each [[leg]] with native boards (one board per leg)")

    @property
    def channels(self) -> int:
        """Channels on one board of this protocol."""
        return BOARD_CHANNELS[self.protocol]


class LegMount(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """One `[[leg]]` table: where the leg sits on the body and what it is."""

    name: str = ""
    position_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The leg's hip centre A1 in the body frame."""
    yaw_deg: float = 0.0
    """Turn of the leg frame about the body's z axis."""
    mirrored: bool = False
    """A left leg: the leg frame's y axis is flipped (a mirror-image build)."""
    leg_file: str | None = None
    """This leg's own leg file (relative to the robot file); omitted: the shared `leg_file`."""
    mass_g: float | None = None
    """This leg's mass; omitted: the leg file's `mass_g`."""
    stance_foot_mm: tuple[float, float] | None = None
    """(x, y) of the standing foot in the leg frame; omitted: `[stance] foot_mm`."""
    port: str = ""
    """Native boards: this leg's board port (empty: given on the command line)."""
    channel_offset: int = 0
    """Maestro / SSC-32: the board channel of this leg's controller channel 0."""

    def __post_init__(self) -> None:
        if self.name:
            check_name(self.name, "`name`")
        if self.port:
            check_name(self.port, "`port`")
        _vector_in(self.position_mm, "position_mm", _MAX_MM)
        _finite_in(self.yaw_deg, "yaw_deg", -180.0, 180.0)
        if self.mass_g is not None:
            _finite_in(self.mass_g, "mass_g", 0.0, 1e4, open_lo=True)
        if self.stance_foot_mm is not None:
            _vector_in(self.stance_foot_mm, "stance_foot_mm", _MAX_MM)
        if not 0 <= self.channel_offset < 32:
            raise ValueError(f"`channel_offset` must be in 0..31, got {self.channel_offset}")


class RobotFile(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A whole robot file. `source` is where it came from; `legs` holds the loaded leg files."""

    name: str = "hexapod"
    leg_file: str | None = None
    """The leg file every leg shares (relative to the robot file); omitted: the built-in leg."""
    body: Body = msgspec.field(default_factory=Body)
    stance: Stance = msgspec.field(default_factory=Stance)
    boards: Boards = msgspec.field(default_factory=Boards)
    leg: tuple[LegMount, ...] = ()
    # Filled in by the loader, not read from the file.
    source: str = ""
    legs: tuple[LegFile, ...] = ()

    def __post_init__(self) -> None:
        check_name(self.name, "`name`")
        if len(self.leg) != 6:
            raise ValueError(
                f"`leg` must list six [[leg]] tables ({', '.join(LEG_NAMES)}), got {len(self.leg)}"
            )
        # Two hips in one place is no body: its support polygon, its length and every moment
        # arm would be zero.
        for i, a in enumerate(self.leg):
            for j in range(i):
                b = self.leg[j].position_mm
                if sum((p - q) ** 2 for p, q in zip(a.position_mm, b, strict=True)) < MIN_HIP_GAP_MM**2:
                    raise ValueError(
                        f"legs {j + 1} and {i + 1} sit less than {MIN_HIP_GAP_MM:g} mm apart "
                        f"(position_mm {list(b)} and {list(a.position_mm)}): every leg needs a hip of its own"
                    )

    def leg_mass_g(self, k: int) -> float:
        """Mass of leg k (0-based): the robot file's, else its leg file's."""
        mount = self.leg[k]
        return self.legs[k].mass_g if mount.mass_g is None else mount.mass_g

    def stance_foot_mm(self, k: int) -> tuple[float, float]:
        """(x, y) of leg k's standing foot in its leg frame."""
        own = self.leg[k].stance_foot_mm
        return self.stance.foot_mm if own is None else own

    def board_channels(self) -> list[tuple[int, int, int]]:
        """Every servo's place on the boards: `(board, board_channel)` per leg k and channel c.

        Returns:
            24 tuples `(board, board_channel, k * 4 + c)` (0-based k, c), in leg order. With
            native boards `board` is the leg; with one Maestro or SSC-32 it is 0.
        """
        out = []
        for k, spec in enumerate(self.legs):
            for c, channel in enumerate(spec.channel.all()):
                if self.boards.protocol == "native":
                    out.append((k, channel.controller_channel, 4 * k + c))
                else:
                    out.append((0, self.leg[k].channel_offset + channel.controller_channel, 4 * k + c))
        return out

    def ports(self) -> tuple[str, ...]:
        """The port of each board as the file gives it (empty where left to the command line)."""
        if self.boards.protocol == "native":
            return tuple(m.port for m in self.leg)
        return (self.boards.port,)


def default_robot_path() -> Path:
    """The built-in default robot file, found through the installed package."""
    return Path(str(resources.files("app").joinpath("default_robot.toml")))


def parse_robot(text: str, *, source: str = "<string>", base: str | Path | None = None) -> RobotFile:
    """Parse and validate robot-file text, and load the leg files it names.

    Args:
        text: the TOML text.
        source: how messages name the file.
        base: folder that relative leg-file paths start from (default: `source`'s folder).

    Raises:
        RobotFileError: one line naming `source`, the key and what is wrong (a broken leg file
            is named too).
    """
    spec = decode_toml(
        text, RobotFile, source=source, error=RobotFileError, reserved=("source", "legs"), explain=_where
    )
    folder = Path(base) if base is not None else Path(source).parent
    cache: dict[str | None, LegFile] = {}
    legs = []
    for k, mount in enumerate(spec.leg):
        name = mount.leg_file if mount.leg_file is not None else spec.leg_file
        key = f"[leg {k + 1}] leg_file" if mount.leg_file is not None else "leg_file"
        if name not in cache:
            path = None if name is None else _relative(folder, name)
            try:
                cache[name] = load_leg(path)
            except LegFileError as exc:
                raise RobotFileError(f"{source}: {key}: {exc}") from None
        legs.append(cache[name])
    spec = msgspec.structs.replace(spec, source=source, legs=tuple(legs))
    _check_boards(spec)
    return spec


def load_robot(path: str | Path | None = None) -> RobotFile:
    """Read a robot file; None reads the built-in default robot.

    Raises:
        RobotFileError: the file (or a leg file it names) is missing, unreadable or invalid.
    """
    file = default_robot_path() if path is None else Path(path)
    try:
        # A regular file of at most a leg file's size: a FIFO or /dev/zero must not hang the read.
        text = read_text(file, limit_bytes=MAX_BYTES)
    except TextFileError as exc:
        raise RobotFileError(f"{shown(file)}: cannot read robot file: {exc}") from None
    return parse_robot(text, source=str(file))


def with_leg_file(spec: RobotFile, path: str | Path) -> RobotFile:
    """The same robot with every leg built from the leg file at `path`.

    Raises:
        RobotFileError: the leg file is broken, or its channels no longer fit the boards.
    """
    try:
        leg = load_leg(path)
    except LegFileError as exc:
        raise RobotFileError(f"--leg: {exc}") from None
    return with_leg(spec, leg)


def with_leg(spec: RobotFile, leg: LegFile) -> RobotFile:
    """The same robot with every leg built from the leg file `leg` (already parsed).

    Raises:
        RobotFileError: the leg's channels no longer fit the boards.
    """
    spec = msgspec.structs.replace(spec, legs=(leg,) * 6)
    _check_boards(spec)
    return spec


def _relative(folder: Path, name: str) -> Path:
    path = Path(name)
    return path if path.is_absolute() else folder / path


def _where(message: str) -> str:
    """`[leg[2].yaw_deg] …` reads better as `[leg 3] yaw_deg: …` (legs count from 1)."""
    match = re.match(r"\[leg\[(\d+)\](?:\.([\w.]+))?\] (.*)", message)
    if match is None:
        return message
    index, key, text = match.groups()
    return f"[leg {int(index) + 1}] {key + ': ' if key else ''}{text}"


def _check_boards(spec: RobotFile) -> None:
    """No board channel twice, every channel within its board, no port twice."""
    count = spec.boards.channels
    seen: dict[tuple[int, int], int] = {}
    for board, channel, servo in spec.board_channels():
        k, c = divmod(servo, 4)
        where = f"{spec.source}: [leg {k + 1}]"
        model = spec.legs[k].hardware.maestro_model if spec.boards.protocol == "maestro" else None
        top = count if model is None else MAESTRO_MODEL_CHANNELS[model]
        if not 0 <= channel < top:
            what = "controller_channel" if spec.boards.protocol == "native" else "channel_offset"
            board_name = (
                f"{spec.boards.protocol} board" if model is None else f"{model} Maestro (its leg file)"
            )
            raise RobotFileError(
                f"{where} {what}: channel {c + 1} lands on board channel {channel}, but a "
                f"{board_name} has channels 0..{top - 1}"
            )
        if (board, channel) in seen:
            other = seen[(board, channel)]
            raise RobotFileError(
                f"{where} channel_offset: channel {c + 1} lands on board channel {channel}, which "
                f"leg {other // 4 + 1} channel {other % 4 + 1} already uses"
            )
        seen[(board, channel)] = servo
    if spec.boards.protocol == "native":
        for k, mount in enumerate(spec.leg):
            if mount.channel_offset:
                raise RobotFileError(
                    f"{spec.source}: [leg {k + 1}] channel_offset: native boards have one leg each; "
                    "use an offset with protocol maestro or ssc32"
                )
        ports = [m.port for m in spec.leg if m.port]
        for port in ports:
            if ports.count(port) > 1:
                raise RobotFileError(f"{spec.source}: [leg] port: {port!r} is given to two legs")
    else:
        for k, mount in enumerate(spec.leg):
            if mount.port:
                raise RobotFileError(
                    f"{spec.source}: [leg {k + 1}] port: with one {spec.boards.protocol} board the "
                    "port goes in [boards] port"
                )
