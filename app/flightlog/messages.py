"""The writer's side of a flight log: queued values made ROS 2 messages and written to MCAP.

`RunWriter` holds the MCAP `Writer`, the channels and the encoders (`cdr`), the run's clock
anchor (monotonic → wall), and one handler per kind of queued item (a tick, an event, a
physics step, and each board message). Only the recorder's writer thread calls it after the
start of the file is written. It also judges board silence: a board that answered and then
says nothing for `SILENT_S` gets a WARN event stamped when it went quiet.

Each message is encoded once; the same bytes go to the file and to every `MessageSink` (the
live stream, `app.flightlog.live`). A run may have sinks and no file.
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, BinaryIO, Protocol

import numpy as np
import numpy.typing as npt
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from app.flightlog.cdr import compile_encoder
from app.flightlog.description import leg_prefix
from app.flightlog.robot import RobotInfo
from app.flightlog.schemas import SCHEMAS, Topics
from app.hardware.drivers import Reply
from app.hardware.native import AckStatus, BoardState
from app.hexapod.frames import rotation_rpy

__all__ = ["LEVELS", "SILENT_S", "MessageSink", "RunWriter", "quaternion_xyzw"]

SILENT_S = 1.0
"""A board that answered and then says nothing for this long is reported silent."""
LEVELS = {"DEBUG": 10, "INFO": 20, "WARN": 30, "ERROR": 40, "FATAL": 50}
"""`rcl_interfaces/Log` levels."""
CHUNK_BYTES = 256 * 1024
"""A chunk closes at this size, or sooner at the recorder's flush."""


class MessageSink(Protocol):
    """Where encoded messages go besides the file (called on the writer thread: return at once)."""

    def begin(self, *, schemas: Mapping[str, str], now_ns: Callable[[], int]) -> None:
        """The run starts: its schemas (name → ros2msg text) and its clock (now, as stamps are)."""

    def message(self, topic: str, schema: str, log_time_ns: int, data: bytes) -> None:
        """One message, CDR-encoded, stamped on the run's clock (wall-anchored ns)."""

    def flush(self) -> None:
        """The writer has handed over everything it had (a good moment to send a batch)."""


def quaternion_xyzw(rotation: npt.ArrayLike) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of a rotation matrix.

    Example:
        >>> [round(v, 6) for v in quaternion_xyzw(rotation_rpy(0.0, 0.0, math.pi / 2))]
        [0.0, 0.0, 0.707107, 0.707107]
    """
    m = np.asarray(rotation, dtype=float)
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2.0
    x = math.copysign(math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2.0, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2.0, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2.0, m[1, 0] - m[0, 1])
    return (x + 0.0, y + 0.0, z + 0.0, w)


class RunWriter:
    """Writes one run's MCAP; see the module docstring.

    Args:
        stream: the open file (None: no file, the sinks only).
        robot: what is driven.
        command: the command line's name, kept in the file's `antleg.run` metadata.
        mono0_ns, wall0_ns: the run's clock anchor (`time.monotonic_ns`, `time.time_ns`).
        boards: the boards' names by index (the recorder appends as bridges are made).
        ticks_from_commands: the first board's commands are the run's ticks.
        sinks: each gets every message as written to the file (the URDF excepted: a sink
            publishes its own, whose mesh URIs it can serve).

    Raises:
        OSError: the start of the file (header, schemas, metadata, URDF) cannot be written.
    """

    def __init__(
        self,
        stream: BinaryIO | None,
        robot: RobotInfo,
        *,
        command: str,
        mono0_ns: int,
        wall0_ns: int,
        boards: list[str],
        ticks_from_commands: bool = False,
        sinks: Sequence[MessageSink] = (),
    ) -> None:
        self.robot = robot
        self._sinks = tuple(sinks)
        self.messages = 0
        self._mono0 = mono0_ns
        self._wall0 = wall0_ns
        self._boards = boards
        self._ticks_from_commands = ticks_from_commands
        self._heard: dict[int, int] = {}
        self._silent: set[int] = set()
        self._tick_index = 0
        self._joint_names = self._all_joint_names()
        self._channels: dict[str, int] = {}
        self._encoders: dict[str, Callable[[Any], bytes]] = {}
        self._schema_ids: dict[str, int] = {}
        self._seq: dict[str, int] = collections.defaultdict(int)
        for name, text in SCHEMAS.items():
            self._encoders[name] = compile_encoder(name, text)
        self._writer: Writer | None = None
        if stream is not None:
            writer = self._writer = Writer(stream, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
            writer.start(profile="ros2", library="antleg flightlog (mcap)")
            for name, text in SCHEMAS.items():
                self._schema_ids[name] = writer.register_schema(name, SchemaEncoding.ROS2, text.encode())
            writer.add_metadata("antleg.run", self._run_metadata(command))
            if robot.urdf is not None:
                urdf = {"data": robot.urdf}
                self._write(Topics.ROBOT_DESCRIPTION, "std_msgs/msg/String", mono0_ns, urdf, sinks=False)
            writer.flush()
        for sink in self._sinks:
            sink.begin(schemas=SCHEMAS, now_ns=self.stamp_now)
        self.handlers: dict[str, Callable[..., None]] = {
            "tick": self._on_tick,
            "event": self._on_event,
            "physics": self._on_physics,
            "command": self._on_command,
            "clamp": self._on_clamp,
            "pulses": self._on_pulses,
            "replies": self._on_replies,
            "handshake": self._on_handshake,
        }
        """Item kind → its handler, called with the item's values after the kind."""

    def flush(self) -> None:
        """Close the chunk in progress and write it (a crash keeps everything before)."""
        if self._writer is not None:
            self._writer.flush()

    def hand_off(self) -> None:
        """Tell every sink that the messages so far are all there is for now."""
        for sink in self._sinks:
            sink.flush()

    def stamp_now(self) -> int:
        """Now on the run's clock, as messages are stamped (wall-anchored ns)."""
        return self._stamp(time.monotonic_ns())

    def finish(self, *, how: str, dropped: int) -> None:
        """The run's end (`antleg.end` metadata), the MCAP summary and footer."""
        if self._writer is None:
            return
        self._writer.add_metadata(
            "antleg.end", {"how": how, "dropped": str(dropped), "messages": str(self.messages)}
        )
        self._writer.finish()

    def watch_silence(self, now_ns: int) -> None:
        """WARN once for each board that has said nothing for `SILENT_S`."""
        for i, heard in self._heard.items():
            if i not in self._silent and now_ns - heard > SILENT_S * 1e9:
                self._silent.add(i)
                went_quiet = heard + int(SILENT_S * 1e9)
                self._log(went_quiet, "WARN", f"boards/{self._board_name(i)}", f"silent for {SILENT_S:g} s")

    def _stamp(self, mono_ns: int) -> int:
        return self._wall0 + (mono_ns - self._mono0)

    def _write(
        self, topic: str, schema: str, mono_ns: int, message: dict[str, Any], *, sinks: bool = True
    ) -> None:
        stamp = self._stamp(mono_ns)
        data = self._encoders[schema](message)  # once, for the file and every sink
        writer = self._writer
        if writer is not None:
            channel = self._channels.get(topic)
            if channel is None:
                channel = writer.register_channel(topic, MessageEncoding.CDR, self._schema_ids[schema])
                self._channels[topic] = channel
            seq = self._seq[topic]
            self._seq[topic] = seq + 1
            writer.add_message(channel, log_time=stamp, data=data, publish_time=stamp, sequence=seq)
        if sinks:
            for sink in self._sinks:
                sink.message(topic, schema, stamp, data)
        self.messages += 1

    def _header(self, mono_ns: int, frame: str = "") -> dict[str, Any]:
        stamp = self._stamp(mono_ns)
        return {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000}, "frame_id": frame}

    def _run_metadata(self, command: str) -> dict[str, str]:
        r = self.robot
        return {
            "kind": r.kind,
            "robot": r.name,
            "legs": str(len(r.legs)),
            "leg_names": ",".join(r.leg_names),
            "leg_digests": ",".join(leg.spec.digest for leg in r.legs),
            "rate_hz": repr(r.rate_hz),
            "command": command,
            "clock": "monotonic, anchored to the wall clock at start",
            "start_wall_ns": str(self._wall0),
        }

    def _all_joint_names(self) -> list[str]:
        names = list(self.robot.legs[0].joint_positions(np.zeros(4)))
        if self.robot.joint_map is not None:
            names = [self.robot.joint_map.get(n, n) for n in names]
        if len(self.robot.legs) == 1:
            return names
        # As `description.hexapod_urdf` names them, so the 3-D panel moves the right leg.
        return [leg_prefix(k) + n for k in range(len(self.robot.legs)) for n in names]

    def _board_name(self, index: int) -> str:
        return self._boards[index]

    # ------------------------------------------------------------------ one handler per kind
    def _on_tick(
        self,
        mono: int,
        t_s: float,
        inputs: npt.ArrayLike,
        foot: npt.ArrayLike | None,
        pose: npt.ArrayLike | None,
    ) -> None:
        legs = self.robot.legs
        q = np.asarray(inputs, dtype=float).reshape(len(legs), 4)
        if foot is None:
            foot_m = np.array([leg.fk(row).foot for leg, row in zip(legs, q, strict=True)]).reshape(-1, 3)
        else:
            foot_m = np.asarray(foot, dtype=float).reshape(len(legs), 3)
        p = np.zeros(6) if pose is None else np.asarray(pose, dtype=float).reshape(6)
        pulses = np.array([leg.pulses_us(row) for leg, row in zip(legs, q, strict=True)])
        index, self._tick_index = self._tick_index, self._tick_index + 1
        self._write(
            Topics.TICK,
            "antleg_msgs/msg/Tick",
            mono,
            {
                "header": self._header(mono),
                "index": index,
                "t_s": float(t_s),
                "inputs_deg": np.degrees(q).ravel().tolist(),
                "pulse_us": pulses.ravel().tolist(),
                "foot_mm": (foot_m * 1e3).ravel().tolist(),
                "body_position_mm": (p[:3] * 1e3).tolist(),
                "body_rpy_deg": np.degrees(p[3:]).tolist(),
            },
        )
        positions = [v for leg, row in zip(legs, q, strict=True) for v in leg.joint_positions(row).values()]
        self._write(
            Topics.JOINT_STATES,
            "sensor_msgs/msg/JointState",
            mono,
            {
                "header": self._header(mono),
                "name": self._joint_names,
                "position": [float(v) for v in positions],
                "velocity": [],
                "effort": [],
            },
        )
        self._write(Topics.TF, "tf2_msgs/msg/TFMessage", mono, {"transforms": self._frames(mono, p, foot_m)})

    def _frames(
        self, mono: int, pose: npt.NDArray[np.float64], foot_m: npt.NDArray[np.float64]
    ) -> list[dict]:
        body = "body"
        qx, qy, qz, qw = quaternion_xyzw(rotation_rpy(float(pose[3]), float(pose[4]), float(pose[5])))
        frames = [self._transform(mono, "world", body, pose[:3], (qx, qy, qz, qw))]
        # Foot targets are in the body frame for a single leg, in the world for a hexapod.
        parent = body if self.robot.kind == "leg" else "world"
        for k, f in enumerate(foot_m):
            child = "foot_target" if len(foot_m) == 1 else f"{leg_prefix(k)}foot_target"
            frames.append(self._transform(mono, parent, child, f, (0.0, 0.0, 0.0, 1.0)))
        return frames

    def _transform(
        self, mono: int, parent: str, child: str, xyz: npt.ArrayLike, quat: tuple[float, float, float, float]
    ) -> dict[str, Any]:
        x, y, z = (float(v) for v in np.asarray(xyz, dtype=float))
        return {
            "header": self._header(mono, parent),
            "child_frame_id": child,
            "transform": {
                "translation": {"x": x, "y": y, "z": z},
                "rotation": {"x": quat[0], "y": quat[1], "z": quat[2], "w": quat[3]},
            },
        }

    def _on_event(self, mono: int, source: int | str, level: str, text: str) -> None:
        name = f"boards/{self._board_name(source)}" if isinstance(source, int) else source
        if isinstance(source, int) and text.startswith("disconnected"):
            self._heard.pop(source, None)  # a board let go of is not silent
        self._log(mono, level, name, text)

    def _log(self, mono: int, level: str, name: str, text: str) -> None:
        stamp = self._header(mono)["stamp"]
        self._write(
            Topics.LOG,
            "rcl_interfaces/msg/Log",
            mono,
            {
                "stamp": stamp,
                "level": LEVELS.get(level, 20),
                "name": name,
                "msg": text,
                "file": "",
                "function": "",
                "line": 0,
            },
        )

    def _on_physics(
        self,
        mono: int,
        t_s: float,
        position: npt.ArrayLike,
        orientation: npt.ArrayLike,
        forces: npt.ArrayLike,
        torques: npt.ArrayLike,
        saturated: npt.ArrayLike,
    ) -> None:
        pos = np.asarray(position, dtype=float).reshape(3)
        quat = np.asarray(orientation, dtype=float).reshape(4)
        self._write(
            Topics.PHYSICS,
            "antleg_msgs/msg/Physics",
            mono,
            {
                "header": self._header(mono, "world"),
                "t_s": float(t_s),
                "body_position_m": pos.tolist(),
                "body_orientation_xyzw": quat.tolist(),
                "contact_force_n": np.asarray(forces, dtype=float).ravel().tolist(),
                "torque_nm": np.asarray(torques, dtype=float).ravel().tolist(),
                "saturated": [bool(v) for v in np.asarray(saturated, dtype=bool).ravel()],
            },
        )
        q = (float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3]))
        frame = self._transform(mono, "world", "sim_body", pos, q)
        self._write(Topics.TF, "tf2_msgs/msg/TFMessage", mono, {"transforms": [frame]})

    def _on_command(self, mono: int, i: int, inputs: Sequence[float] | None, target: Sequence[float]) -> None:
        self._write(
            Topics.board(self._board_name(i), "command"),
            "antleg_msgs/msg/Command",
            mono,
            {
                "header": self._header(mono),
                "inputs_deg": [] if inputs is None else [math.degrees(v) for v in inputs],
                "target_us": [float(v) for v in target],
            },
        )
        if self._ticks_from_commands and i == 0 and inputs is not None:
            self._on_tick(mono, (mono - self._mono0) / 1e9, [inputs], None, None)

    def _on_clamp(self, mono: int, i: int, requested: Sequence[float], applied: Sequence[float]) -> None:
        topic = Topics.board(self._board_name(i), "clamp")
        for channel, (want, got) in enumerate(zip(requested, applied, strict=True), start=1):
            if want != got:
                message = {
                    "header": self._header(mono),
                    "channel": channel,
                    "requested_us": float(want),
                    "applied_us": float(got),
                    "by_us": float(got) - float(want),
                }
                self._write(topic, "antleg_msgs/msg/Clamp", mono, message)

    def _on_pulses(self, mono: int, i: int, seq: int | None, pulses_q: Sequence[int]) -> None:
        self._write(
            Topics.board(self._board_name(i), "pulses"),
            "antleg_msgs/msg/Pulses",
            mono,
            {
                "header": self._header(mono),
                "seq": -1 if seq is None else int(seq),
                "pulse_us": [q / 4.0 for q in pulses_q],
            },
        )

    def _on_replies(self, mono: int, i: int, replies: Sequence[Reply]) -> None:
        self._heard[i] = mono
        if i in self._silent:
            self._silent.discard(i)
            self._log(mono, "INFO", f"boards/{self._board_name(i)}", "answers again")
        name = self._board_name(i)
        for reply in replies:
            seq = -1 if reply.seq is None else reply.seq
            t = reply.telemetry
            if t is not None:
                self._write(
                    Topics.board(name, "telemetry"),
                    "antleg_msgs/msg/Telemetry",
                    mono,
                    {
                        "header": self._header(mono),
                        "seq": seq,
                        "acked_seq": t.acked_seq,
                        "applied_us": [q / 4.0 for q in t.applied_q],
                        "state": _name_of(BoardState, t.state),
                        "crc_errors": t.crc_errors,
                        "clamp_hits": t.clamp_hits,
                        "watchdog_trips": t.watchdog_trips,
                    },
                )
            a = reply.ack
            if a is not None:
                self._write(
                    Topics.board(name, "ack"),
                    "antleg_msgs/msg/Ack",
                    mono,
                    {
                        "header": self._header(mono),
                        "seq": seq,
                        "acked_seq": a.acked_seq,
                        "status": a.status,
                        "status_name": _name_of(AckStatus, a.status),
                    },
                )

    def _on_handshake(
        self,
        mono: int,
        i: int,
        ok: bool,
        reason: str | None,
        firmware: str | None,
        board_errors: int | None,
        port: str,
        protocol: str,
    ) -> None:
        self._write(
            Topics.board(self._board_name(i), "handshake"),
            "antleg_msgs/msg/Handshake",
            mono,
            {
                "header": self._header(mono),
                "port": port,
                "protocol": protocol,
                "ok": bool(ok),
                "reason": reason or "",
                "firmware": firmware or "",
                "board_errors": -1 if board_errors is None else int(board_errors),
            },
        )


def _name_of(kind: Any, value: int) -> str:
    try:
        return str(kind(value).name)
    except ValueError:
        return str(value)
