"""A run's figures from its log: duration, boards, ticks, skew, clamps, faults, how it ended.

Skew across boards: a group commands every board once per tick, so the k-th command of each
board is tick k; the tick's frame on a board is the first target frame written after that
command, and the spread of those frames' stamps across the boards is the tick's skew (how far
apart the boards received one tick). The median and the largest are reported.
"""

from __future__ import annotations

import bisect
import dataclasses
import statistics
from collections.abc import Iterator
from typing import Any

from app.flightlog.reader import LogFile, LogMessage
from app.flightlog.schemas import Topics

__all__ = ["BoardSummary", "Fault", "RunSummary", "csv_rows", "summarise"]

_ERROR = 40


@dataclasses.dataclass(frozen=True)
class BoardSummary:
    """One board's share of the run."""

    name: str
    frames: int
    telemetry: int
    acks: int
    handshake: str
    """`ok (firmware ...)`, the failure's reason, or `none logged`."""
    clamp_hits: dict[int, int]
    """Channel (1..4) → clamps the bridge applied."""


@dataclasses.dataclass(frozen=True)
class Fault:
    """An ERROR (or worse) event."""

    t_s: float
    source: str
    text: str


@dataclasses.dataclass(frozen=True)
class RunSummary:
    """See the module docstring; times are seconds from the run's first message."""

    path: str
    robot: str
    kind: str
    command: str
    duration_s: float
    ticks: int
    messages: int
    boards: tuple[BoardSummary, ...]
    skew_ms_median: float | None
    skew_ms_max: float | None
    faults: tuple[Fault, ...]
    ended: str
    complete: bool
    cut_reason: str | None
    dropped: int | None
    """Messages the recorder could not write (None: the log does not say, it was cut short)."""
    undecodable: int = 0
    """Messages in the file that could not be decoded (a damaged file)."""
    foreign_schemas: tuple[str, ...] = ()
    """Schemas named as antleg's whose contents are not (their messages are not read)."""

    def to_dict(self) -> dict[str, Any]:
        """For `--json`."""
        out = dataclasses.asdict(self)
        for board in out["boards"]:
            board["clamp_hits"] = {str(k): v for k, v in board["clamp_hits"].items()}
        return out

    def lines(self) -> Iterator[str]:
        """The summary for people (text from the log as it is: `antleg log` escapes it when printing)."""
        state = "complete" if self.complete else f"CUT SHORT ({self.cut_reason})"
        yield f"{self.path}: {self.kind} {self.robot!r} by antleg {self.command}, {state}"
        yield f"  duration   {self.duration_s:.3f} s, {self.ticks} ticks, {self.messages} messages" + (
            f", {self.dropped} dropped" if self.dropped else ""
        )
        if self.undecodable:
            yield f"  DAMAGED    {self.undecodable} messages could not be decoded"
        if self.foreign_schemas:
            yield f"  FOREIGN    schemas not antleg's under its names: {', '.join(self.foreign_schemas)}"
        for b in self.boards:
            clamps = ", ".join(f"ch{c} {n}" for c, n in sorted(b.clamp_hits.items())) or "none"
            yield (
                f"  board {b.name}: handshake {b.handshake}; {b.frames} frames, {b.telemetry} TELEM, "
                f"{b.acks} ACK; clamps {clamps}"
            )
        if self.skew_ms_median is not None:
            median, worst = self.skew_ms_median, self.skew_ms_max
            yield f"  skew       median {median:.3f} ms, max {worst:.3f} ms across boards"
        for f in self.faults:
            yield f"  fault      t = {f.t_s:.3f} s {f.source}: {f.text}"
        yield f"  ended      {self.ended}"


def summarise(log: LogFile) -> RunSummary:
    """The figures of `log`."""
    run = log.metadata["antleg.run"]
    end = log.metadata.get("antleg.end")
    t0 = min((m.log_time_ns for m in log.messages), default=0)
    t1 = max((m.log_time_ns for m in log.messages), default=0)
    names = [n for n in run.get("leg_names", "").split(",") if n]
    boards = []
    per_board: list[tuple[list[int], list[int]]] = []
    for topic_name in _board_tokens(log):
        frames = log.topic(f"{topic_name}/pulses", "antleg_msgs/msg/Pulses")
        clamp_hits: dict[int, int] = {}
        for m in log.topic(f"{topic_name}/clamp", "antleg_msgs/msg/Clamp"):
            clamp_hits[m.message.channel] = clamp_hits.get(m.message.channel, 0) + 1
        shakes = log.topic(f"{topic_name}/handshake", "antleg_msgs/msg/Handshake")
        boards.append(
            BoardSummary(
                name=_display(topic_name, names),
                frames=len(frames),
                telemetry=len(log.topic(f"{topic_name}/telemetry", "antleg_msgs/msg/Telemetry")),
                acks=len(log.topic(f"{topic_name}/ack", "antleg_msgs/msg/Ack")),
                handshake=_handshake(shakes[-1]) if shakes else "none logged",
                clamp_hits=clamp_hits,
            )
        )
        commands = log.topic(f"{topic_name}/command", "antleg_msgs/msg/Command")
        if frames and commands:
            sent = sorted(m.log_time_ns for m in frames if any(m.message.pulse_us))
            per_board.append((sorted(m.log_time_ns for m in commands), sent))
    skews = _skews(per_board) if len(per_board) > 1 else []
    logs = log.topic(Topics.LOG, "rcl_interfaces/msg/Log")
    faults = tuple(
        Fault((m.log_time_ns - t0) / 1e9, m.message.name, m.message.msg)
        for m in logs
        if m.message.level >= _ERROR
    )
    ends = [m.message.msg for m in logs if m.message.msg.startswith("run ended: ")]
    if end is not None:
        ended = end.get("how", "?")
    elif ends:
        ended = ends[-1].removeprefix("run ended: ")
    else:
        ended = f"cut short at t = {(t1 - t0) / 1e9:.3f} s (the log ends there)"
    return RunSummary(
        path=log.path,
        robot=run.get("robot", "?"),
        kind=run.get("kind", "?"),
        command=run.get("command", "?"),
        duration_s=(t1 - t0) / 1e9,
        ticks=len(log.topic(Topics.TICK, "antleg_msgs/msg/Tick")),
        messages=len(log.messages),
        boards=tuple(boards),
        skew_ms_median=statistics.median(skews) if skews else None,
        skew_ms_max=max(skews) if skews else None,
        faults=faults,
        ended=ended,
        complete=log.complete,
        cut_reason=log.cut_reason,
        dropped=int(end["dropped"]) if end is not None and end.get("dropped", "").isdigit() else None,
        undecodable=log.undecodable,
        foreign_schemas=log.foreign_schemas,
    )


def _skews(per_board: list[tuple[list[int], list[int]]]) -> list[float]:
    """Each tick's spread (ms) of the frames that carried it; see the module docstring."""
    out = []
    for k in range(min(len(commands) for commands, _ in per_board)):
        stamps = []
        for commands, sent in per_board:
            i = bisect.bisect_left(sent, commands[k])
            if i == len(sent):
                break
            stamps.append(sent[i])
        else:
            out.append((max(stamps) - min(stamps)) / 1e6)
    return out


def _board_tokens(log: LogFile) -> list[str]:
    """`/boards/<name>` prefixes in order of appearance."""
    out: dict[str, None] = {}
    for topic in log.topics:
        parts = topic.split("/")
        if len(parts) == 4 and parts[1] == "boards":
            out["/".join(parts[:3])] = None
    return list(out)


def _display(prefix: str, names: list[str]) -> str:
    token = prefix.rsplit("/", 1)[1]
    for name in names:
        if Topics.board(name, "x").rsplit("/", 2)[1] == token:
            return name
    return token


def _handshake(m: LogMessage) -> str:
    h = m.message
    if h.ok:
        return f"ok ({h.protocol} on {h.port}" + (f", firmware {h.firmware!r})" if h.firmware else ")")
    return f"FAILED ({h.reason})"


def csv_rows(log: LogFile, topic: str) -> Iterator[list[str]]:
    """One topic as CSV rows: a header, then `log_t_s` (from the run's first message) and every field
    of each message, arrays one column per element (`pulse_us_1`, ...), headers left out.

    Raises:
        KeyError: no message on `topic`.
    """
    messages = log.topic(topic)
    if not messages:
        raise KeyError(topic)
    t0 = min(m.log_time_ns for m in log.messages)
    flat = [_flatten(m.message) for m in messages]
    columns: dict[str, None] = {}
    for row in flat:
        columns.update(dict.fromkeys(row))
    yield ["log_t_s", *columns]
    for m, row in zip(messages, flat, strict=True):
        yield [f"{(m.log_time_ns - t0) / 1e9:.9f}", *(row.get(c, "") for c in columns)]


def _flatten(msg: Any, prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    for field in getattr(msg, "__slots__", ()):
        if field == "header" or (field == "stamp" and not prefix):
            continue
        value = getattr(msg, field)
        name = f"{prefix}{field}"
        if hasattr(value, "__slots__"):
            out.update(_flatten(value, f"{name}."))
        elif isinstance(value, list | tuple):
            for i, v in enumerate(value, start=1):
                if hasattr(v, "__slots__"):
                    out.update(_flatten(v, f"{name}_{i}."))
                else:
                    out[f"{name}_{i}"] = _text(v)
        else:
            out[name] = _text(value)
    return out


def _text(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)
