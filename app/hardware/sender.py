"""The sender and its flow control: latest-wins all the way to the wire.

- `Sender` is the bridge's member of a `TickClock` (app.hardware.clock): it owns the link,
  handshakes, then sends a frame per tick (the newest target, slew-limited; or only a
  keep-alive while disarmed or `gated`), the urgent frames (E-STOP, disarm, ARM) at once, and
  reads replies. A lost link (`LinkLost`) disarms and reconnects; any other exception is a
  FAULT: outputs off over a write path of its own, nothing more sent, the reason kept.
- It stops a board itself, latched until the user arms again: one whose reported applied
  pulses stop following the targets it took (`health.Follow`, on every TELEM), one that resets
  or stops on its own while armed, one that turns its outputs on again after it took an
  outputs-off frame, and one whose port comes back (the first bytes it gets are outputs off,
  before the handshake). A board with telemetry gets no target after ARM until it has reported
  where its outputs resumed: the slew and the rule start from there.
- It also stops, armed, a board that has said nothing for `SILENT_LIMIT_S` (its watchdog is
  about to act; the E-STOP waits first in line for the link to come back) and one that reports
  its watchdog's failsafe (RELAXED: resuming from there would jump from wherever the failsafe
  left the servos).
- A board with telemetry is sent each slew step only once it has confirmed the one before: a
  link that stalls and heals hands the board queued frames of which it applies the newest, and
  that newest is then one step from the last it applied, never `WINDOW` steps.
- `FlowWindow`: at most `WINDOW` frames the board has not confirmed (native: TELEM/ACK
  `acked_seq`; Maestro and SSC-32: the reply each frame asks for), and no new frame while the
  OS still holds more than a few frames' bytes (`out_waiting`, where the serial driver can
  tell). A stalled board therefore finds at most `WINDOW` old frames waiting when it resumes,
  and the newest target follows as soon as it catches up.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import math
import threading
import time
from collections.abc import Callable

from app.hardware import HardwareError
from app.hardware.clock import Batch, TickClock
from app.hardware.drivers import Driver, Outgoing, Reply, make_driver
from app.hardware.health import SILENT_LIMIT_S, Follow
from app.hardware.link import Handshake, HandshakeResult, LinkLost, Wire
from app.hardware.native import BoardState, Telemetry, seq_after
from app.hardware.observer import BoardObserver
from app.hardware.pulses import Slew
from app.hardware.status import OUTPUTS_ON, Shared, state_name

__all__ = ["PROBE_S", "WINDOW", "FlowWindow", "Sender"]

WINDOW = 3
"""Most frames written and not yet confirmed by the board."""
PROBE_S = 0.5
"""While the window is full: a harmless query this often, so a board that lost replies (or
rebooted and forgot our sequence numbers) is found again."""
_LOST_S = 0.2
"""The board answered after our last frame and then said nothing for this long: the replies
still missing were lost on the wire (FIFO protocols only)."""
_PENDING_TOKENS = 256
_OFF_WAIT_S = 0.25
"""How long a FAULT waits for room to write the outputs-off frame."""


class FlowWindow:
    """Frames written and not yet confirmed; see the module docstring.

    Tokens are the driver's (native sequence numbers, or the Maestro's / SSC-32's query count),
    16 bits, and a reply confirms its token and every earlier one.
    """

    def __init__(self, *, frame_bytes: int) -> None:
        self._frame_bytes = frame_bytes
        self._open: collections.deque[int] = collections.deque()
        self._targets: set[int] = set()
        self._last_tx = -math.inf
        self._last_rx = -math.inf
        self._last_probe = -math.inf

    @property
    def unacked(self) -> int:
        """Frames the board has not confirmed."""
        return len(self._open)

    @property
    def unacked_targets(self) -> int:
        """Target frames among them."""
        return len(self._targets)

    def sent(self, token: int | None, now: float, *, target: bool = False) -> None:
        """A frame that asks for a reply went out (`target`: it carries pulses)."""
        if token is None:
            return
        self._open.append(token & 0xFFFF)
        if target:
            self._targets.add(token & 0xFFFF)
        self._last_tx = now

    def acked(self, token: int, now: float) -> None:
        """The board confirmed `token` (and so every earlier frame)."""
        self._last_rx = now
        open_ = self._open
        if token not in open_:
            # A token we never sent (a rebooted board): it confirms nothing of ours.
            return
        while open_ and seq_after(token, open_[0]):
            self._targets.discard(open_.popleft())

    def full(self, out_waiting: int) -> bool:
        """No new frame now: too many unconfirmed, or the OS buffer holds several frames."""
        return len(self._open) >= WINDOW or out_waiting > WINDOW * self._frame_bytes

    def probe_due(self, now: float) -> bool:
        """While full: time for one harmless query."""
        if now - self._last_probe >= PROBE_S:
            self._last_probe = now
            return True
        return False

    def replies_lost(self, now: float) -> bool:
        """The board answered after our last frame, then went quiet with frames still open."""
        return bool(self._open) and self._last_rx > self._last_tx and now - self._last_rx > _LOST_S

    def reset(self) -> None:
        """Forget every open frame (a new link, or replies given up as lost)."""
        self._open.clear()
        self._targets.clear()


class Sender:
    """The bridge's part of the clock for one connection; see the module docstring.

    A `TickClock` steps it (`service` every pass, `tick` once per tick); a single bridge has a
    clock of its own, the bridges of a body share one.

    Args:
        shared: the state it shares with the façade (hold its lock).
        link, driver: the open port and the protocol, before the handshake.
        opener: opens the port again after a lost link.
        clock: the clock that steps it.
        slew_step_us: largest pulse change per tick.
    """

    def __init__(
        self,
        shared: Shared,
        link: Wire,
        driver: Driver,
        *,
        opener: Callable[[], Wire],
        clock: TickClock,
        slew_step_us: float,
        reconnect_s: float,
        handshake_s: float,
        observer: BoardObserver | None = None,
    ) -> None:
        self.s = shared
        self.clock = clock
        self._opener = opener
        self._observer = observer
        self._rate_hz = shared.rate_hz
        self._reconnect_s = reconnect_s
        self._handshake_s = handshake_s
        self._slew = Slew(slew_step_us)
        self._alive = True
        self._next_reopen = -math.inf
        self._first_done = threading.Event()
        self._first_result: HandshakeResult | None = None
        self._link: Wire | None = None
        self._handshake: Handshake | None = None
        self._window = FlowWindow(frame_bytes=64)
        self._pending = b""
        self._off_bytes = b""
        self._tokens: dict[int, float] = {}
        self._stage = "connect"
        self._owed = False
        self._config_token: int | None = None
        self._follow = Follow()
        self._armed_at: float | None = None
        """When the newest ARM went out: an armed board's silence counts from it at the earliest."""
        self._stepped = False
        """A target has gone out since ARM (the board's confirmation of it is then awaited)."""
        self._resume_q: tuple[int, ...] | None = None
        """Where a board with telemetry said its outputs resumed at ARM (None: not confirmed yet)."""
        self._events: list[str] = []
        """What to tell the observer once the shared lock is released."""
        self._attach(link, driver)

    def start(self, *, timeout_s: float) -> HandshakeResult | None:
        """Join the clock and wait for the first handshake's verdict (None: no verdict in time)."""
        self.clock.add(self)
        self._first_done.wait(timeout_s)
        return self._first_result

    def stop(self, *, hold: bool) -> None:
        """Leave the clock (outputs off first, unless `hold`) and close the link."""
        self.clock.remove(self)  # from here on only this thread touches the link
        if self._alive:
            self._alive = False
            self._shutdown(hold=hold)
        self._detach()

    # ------------------------------------------------------------------ what the clock calls
    def fds(self) -> tuple[list[int], list[int], float | None]:
        """The link's descriptor to read (and to write while a frame is half out), the longest sleep."""
        link = self._link
        if not self._alive:
            return [], [], None
        if link is None:
            return [], [], max(0.0, self._next_reopen - time.monotonic())
        fd = link.fd
        if fd is None:
            return [], [], 0.002  # URL handlers without a descriptor (loop://): poll
        poll = 0.01 if self._handshake is not None else None
        if link.buffered():
            poll = 0.0
        return [fd], [fd] if self._pending else [], poll

    def batch(self) -> Batch | None:
        """The shared port the link writes through (None for a port of its own)."""
        link = self._link
        return None if link is None else link.batch()

    def service(self, now: float, readable: set[int], writable: set[int]) -> bool:
        """Reconnect, handshake, read replies, send urgent frames; False once done (a FAULT)."""
        if not self._alive:
            return False
        try:
            self._service(now, readable, writable)
        except Exception as exc:  # any failure at all: stop the outputs and say why
            self._enter_fault(exc)
        return self._alive

    def tick(self, now: float) -> bool:
        """This tick's frame (the newest target, slew-limited, or a keep-alive); False once done."""
        if not self._alive:
            return False
        link = self._link
        if link is None or self._handshake is not None:
            return True
        try:
            try:
                self._check_silence(now)
                self._urgent(link)
                self._frame(link, now)
            except LinkLost as exc:
                self._lost(str(exc))
        except Exception as exc:
            self._enter_fault(exc)
        return self._alive

    # ------------------------------------------------------------------ steps
    def _service(self, now: float, readable: set[int], writable: set[int]) -> None:
        link = self._link
        if link is None:
            self._stage = "reconnect"
            if now >= self._next_reopen and not self._reopen():
                self._next_reopen = now + self._reconnect_s
            return
        try:
            fd = link.fd
            if self._pending and (fd is None or fd in writable):
                self._flush(link)
            incoming = fd is None or fd in readable or link.buffered()
            if self._handshake is not None:
                if not self._shake(link, incoming=incoming):
                    self._alive = False  # the first connect failed: connect() says why
                return
            with self.s.lock:
                reconfigure, self.s.reconfigure = self.s.reconfigure, False
            if reconfigure and self.s.driver is not None and self.s.cal is not None:
                self.s.driver.limits = self.s.cal.limits
                self._hello(link, self.s.driver)
            if incoming:
                self._read(link)
            self._urgent(link)
            # A tick held back for the board is sent as soon as the board catches up, not a
            # whole tick later: the newest target, once.
            if self._owed and not self._pending and not self._window.full(link.out_waiting()):
                self._frame(link, now)
        except LinkLost as exc:
            self._lost(str(exc))

    def _attach(self, link: Wire, driver: Driver, *, reconnect: bool = False) -> None:
        self._link, self.s.driver = link, driver
        self._pending = b""
        self._slew.restart()
        self._tokens.clear()
        # (A copy measures a target frame without using up one of the driver's sequence numbers.)
        spare = copy.copy(driver)
        self._window = FlowWindow(frame_bytes=len(spare.targets(driver.limits.home_q).data))
        self._off_bytes = spare.off().data
        self._handshake = Handshake(driver, port=link.port, baud=link.baud, timeout_s=self._handshake_s)
        self._follow.stop()
        self._resume_q = None
        self._stepped, self._armed_at = False, None
        with self.s.lock:
            self.s.off_token, self.s.off_confirmed = None, False
            self.s.since = time.monotonic()
            self.s.telem = None
            self.s.last_rx = None
            self.s.rtts.clear()
            self.s.ready = False
            self.s.config = "pending"
            self.s.q_by_token.clear()
            if reconnect:
                self.s.reconnects += 1
                self.s.sticky = ["reconnected: E-STOPped; arm again to resume"]
                # A board that comes back is stopped before anything else, and stays stopped.
                self.s.estop = True
                self.s.stopped = "came back on a port that had vanished"
            self.s.link_up = True
        if reconnect:
            first = driver.stop_first()
            self._write(link, first, sent_q=(0, 0, 0, 0))
            if self._observer is not None:
                self._observer.on_event("WARN", f"reconnected to {link.port}: E-STOP first; arm again")

    def _detach(self) -> None:
        link, self._link = self._link, None
        if link is not None:
            link.close()

    def _shake(self, link: Wire, *, incoming: bool) -> bool:
        """One step of the handshake; False when the first connect failed."""
        hs, driver = self._handshake, self.s.driver
        assert hs is not None and driver is not None
        if not hs.started:
            if self._pending:
                return True  # the E-STOP a returning board gets first is still going out
            self._stage = "handshake"
            link.discard_input()
            self._write(link, hs.start(time.monotonic()))
            # What woke this pass was just discarded: an empty read now would look like a
            # closed port.
            incoming = link.buffered()
        if incoming:
            self._read(link)
        for out in hs.extra:
            self._write(link, out)
        hs.extra.clear()
        result = hs.verdict(time.monotonic())
        if result is None:
            return True
        self._handshake = None
        if self._observer is not None:
            self._observer.on_handshake(
                ok=result.ok,
                reason=result.reason,
                firmware=result.firmware,
                board_errors=result.board_errors,
                port=link.port,
                protocol=driver.name,
            )
        first = not self._first_done.is_set()
        if result.ok:
            with self.s.lock:
                self.s.ready = True
                self.s.error = None  # (the last reconnect's reason, kept while it handshook)
                self.s.firmware = result.firmware
                self.s.board_errors = result.board_errors
            self._window.reset()
            self._hello(link, driver)
        if first:
            self._first_result = result
            self._first_done.set()
            return result.ok
        if not result.ok:
            self._lost(result.reason or "the board did not answer")
        else:
            with self.s.lock:
                self.s.off_pending = True  # again, now asking for the answer that confirms it
        return True

    def _hello(self, link: Wire, driver: Driver) -> None:
        """The configuration frames (native CONFIG, Maestro speeds), once the board has answered."""
        self._stage = "encode"
        frames = driver.hello()
        # The first frame's answer says the board took its configuration (native: CONFIG's ACK;
        # Maestro: the reply to the query after the speeds). Nothing to confirm: taken.
        self._config_token = frames[0].token if frames else None
        with self.s.lock:
            self.s.config = "pending" if self._config_token is not None else "ok"
        for out in frames:
            self._write(link, out)

    def _read(self, link: Wire) -> None:
        self._stage = "read"
        data = link.read_some()
        driver = self.s.driver
        if not data or driver is None:
            return
        replies = driver.feed(data)
        if replies and self._observer is not None:
            self._observer.on_replies(replies)  # stamped on arrival
        self._stage = "reply"
        now = time.monotonic()
        hs = self._handshake
        if hs is not None:
            hs.on_bytes(len(data))
            for reply in replies:
                hs.on_reply(reply, now)
            return
        for reply in replies:
            self._on_reply(reply, now)
        events, self._events = self._events, []
        if self._observer is not None:
            for text in events:
                self._observer.on_event("ERROR", text)

    def _on_reply(self, reply: Reply, now: float) -> None:
        token = reply.token
        sent = self._tokens.pop(token, None) if token is not None else None
        if token is not None:
            self._window.acked(token, now)
        with self.s.lock:
            self.s.last_rx = now
            self.s.unacked = self._window.unacked_targets
            if sent is not None:
                self.s.rtts.append(now - sent)
            if token is not None:
                # The board has taken every frame up to `token`: its target is the newest of them.
                taken = [t for t in self.s.q_by_token if seq_after(token, t)]
                if taken:
                    newest = max(taken, key=lambda t: (t - token) & 0xFFFF)
                    self.s.settled_q = self.s.q_by_token[newest]
                    for t in taken:
                        del self.s.q_by_token[t]
            if reply.error_bits is not None and token is not None:
                self.s.board_errors = (self.s.board_errors or 0) | reply.error_bits
            if reply.info is not None:
                self.s.firmware = reply.info.firmware
            if reply.positions_q is not None:
                self.s.positions_q = reply.positions_q
            telem = reply.telemetry
            off = self.s.off_token
            if off is not None and token is not None and seq_after(token, off):
                if telem is not None:
                    self.s.off_confirmed = telem.state not in OUTPUTS_ON
                elif self.s.driver is not None and not self.s.driver.has_telemetry:
                    self.s.off_confirmed = True
            if telem is not None:
                self.s.telem = telem
                if telem.state in (BoardState.DISARMED, BoardState.ESTOP):
                    self._board_dropped_out(telem.acked_seq, state_name(telem.state))
                elif not self.s.armed:
                    self._rearmed_itself(telem.acked_seq, state_name(telem.state))
                else:
                    self._check_following(telem, now)
            ack = reply.ack
            if ack is not None and ack.status == 3:
                self._board_dropped_out(ack.acked_seq, "not armed")
            if ack is not None and ack.acked_seq == self._config_token and self.s.config == "pending":
                if ack.status == 0:
                    self.s.config = "ok"
                else:
                    self.s.config = f"refused (status {ack.status})"
                    self.s.sticky.append(f"the board refused CONFIG (status {ack.status})")
            elif ack is None and token is not None and token == self._config_token:
                self.s.config = "ok"

    def _board_dropped_out(self, acked_seq: int, why: str) -> None:
        # The board is off while we believe it armed: it reset or stopped on its own. Never
        # re-arm behind the user's back.
        if (
            self.s.armed
            and self.s.arm_token is not None
            and not self.s.arm_pending
            and seq_after(acked_seq, self.s.arm_token)
            and acked_seq != self.s.arm_token
        ):
            self._stop_itself(f"stopped on its own ({why})")

    def _rearmed_itself(self, acked_seq: int, state: str) -> None:
        # Outputs on after the board took our outputs-off frame, and nobody armed it.
        off = self.s.off_token
        if off is not None and seq_after(acked_seq, off) and not self.s.arm_pending:
            self._stop_itself(f"turned its outputs on again by itself ({state}) after E-STOP")

    def _check_following(self, telem: Telemetry, now: float) -> None:
        """Armed: start the rule once ARM is confirmed, then check every ACTIVE report (lock held)."""
        s = self.s
        confirmed = s.arm_token is not None and not s.arm_pending and seq_after(telem.acked_seq, s.arm_token)
        if not confirmed:
            return
        if self._resume_q is None:
            # The board resumed at its own targets: the slew and the rule start from there.
            self._resume_q = telem.applied_q
            s.settled_q = None
            self._follow.start(now, telem.applied_q)
        if telem.state == BoardState.RELAXED:
            self._stop_itself("had its watchdog tripped and its failsafe act (RELAXED: no frame reached it)")
            return
        if telem.state != BoardState.ACTIVE:
            return  # HOLD keeps the pulses (its trips are counted); the next step resumes from them
        why = self._follow.report(now, s.settled_q, telem.applied_q)
        s.follow_checked, s.follow_worst_q = self._follow.checked, self._follow.worst_q
        if why is not None:
            self._stop_itself(why)

    def _check_silence(self, now: float) -> None:
        """Armed and no answer for `SILENT_LIMIT_S`: stop the board before its watchdog lets go."""
        s = self.s
        with s.lock:
            if not s.armed or s.arm_pending or self._armed_at is None or s.estop:
                return
            heard = max(self._armed_at, s.last_rx if s.last_rx is not None else -math.inf)
            if now - heard > SILENT_LIMIT_S:
                self._stop_itself(f"went silent: no answer from the board for {now - heard:.1f} s")

    def _stop_itself(self, why: str) -> None:
        """E-STOP the board now and latch it until the user arms again (lock held)."""
        s = self.s
        s.armed = s.arm_pending = False
        s.estop = s.off_pending = True
        if s.stopped is None:
            s.stopped = why
        s.sticky.append(f"the board {why}: E-STOPped; arm again")
        self._follow.stop()
        self._resume_q = None
        self._events.append(f"the board {why}: E-STOP")

    def _urgent(self, link: Wire) -> None:
        """E-STOP, disarm and ARM, without waiting for the tick or the window."""
        driver = self.s.driver
        assert driver is not None
        if self._pending:
            self._flush(link)
            if self._pending:
                return
        with self.s.lock:
            off, self.s.off_pending = self.s.off_pending, False
            arm = self.s.arm_pending and not off
            if arm:
                self.s.arm_pending = False
            ask, self.s.positions_pending = self.s.positions_pending, False
            if ask:
                self.s.positions_asked, self.s.positions_q = self.s.sent_q, None
        self._stage = "encode"
        if off:
            self._write(link, driver.off(), sent_q=(0, 0, 0, 0))
            if self._pending:
                return
        positions = getattr(driver, "positions", None)
        if ask and positions is not None and not off:
            self._write(link, positions())
            if self._pending:
                return
        if arm:
            self._slew.restart()  # the slew restarts from where the outputs resume
            self._follow.stop()
            self._resume_q = None
            self._stepped = False
            self._armed_at = time.monotonic()
            self._stage = "encode"
            out = driver.arm()
            with self.s.lock:
                self.s.q_by_token.clear()  # targets sent before ARM say nothing of what follows
                self.s.settled_q = None
                if out is not None:
                    self.s.arm_token = out.token
            if out is not None:
                self._write(link, out)

    def _frame(self, link: Wire, now: float) -> None:
        """The tick's frame: the newest target (armed, not gated) or a keep-alive query."""
        driver = self.s.driver
        assert driver is not None
        if self._pending:
            self._flush(link)
            if self._pending:
                self._held(now)
                return
        window = self._window
        if window.full(link.out_waiting()):
            self._held(now)
            if window.replies_lost(now) and hasattr(driver, "forget_replies"):
                lost = driver.forget_replies()
                window.reset()
                self._tokens.clear()
                with self.s.lock:
                    self.s.sticky.append(f"{lost} replies lost on the wire")
            elif window.probe_due(now):
                self._stage = "encode"
                self._write(link, driver.ping())
            return
        self._stage = "encode"
        self._owed = False
        cal = self.s.cal
        assert cal is not None
        with self.s.lock:
            moving = self.s.armed and not self.s.gated and not self.s.off_pending
            target, sent_q, settled_q = self.s.target_us, self.s.sent_q, self.s.settled_q
            self.s.missed_run = 0
        last = sent_q
        again = None
        if moving and driver.has_telemetry:
            # No target until the board has confirmed ARM and said where its outputs resumed.
            moving, last = self._resume_q is not None, self._resume_q
            limited = math.isfinite(self._slew.step_us)  # unlimited: the newest target, whatever came before
            if limited and self._stepped and sent_q is not None and settled_q != sent_q:
                again = sent_q  # the last step is not confirmed yet: send it again, not one beyond
        if moving:
            q = again if again is not None else self._slew.next(cal, target, last)  # type: ignore[arg-type]
            self._write(link, driver.targets(q), sent_q=q)
            self._stepped = True
        else:
            # Disarmed (or armed and waiting for the rest of the body): keep the link alive and
            # leave the outputs as they are. A board holding a pose (an earlier run's last one)
            # keeps it: switching it off would drop the leg, and nothing may move before ARM.
            # Going limp is the user's E-STOP or disarm, sent as an urgent frame.
            self._write(link, driver.ping())

    def _held(self, now: float) -> None:
        self._owed = True
        with self.s.lock:
            self.s.dropped += 1
            self.s.missed_run += 1
            self.s.last_drop = now

    def _write(self, link: Wire, out: Outgoing, *, sent_q: tuple[int, ...] | None = None) -> None:
        self._stage = "write"
        n = link.write_some(out.data)
        self._pending = out.data[n:]
        now = time.monotonic()
        if out.token is not None:
            self._tokens[out.token] = now
            if len(self._tokens) > _PENDING_TOKENS:
                self._tokens.pop(next(iter(self._tokens)))
            if self._handshake is None:
                self._window.sent(out.token, now, target=bool(sent_q and any(sent_q)))
        if sent_q is not None and self._observer is not None:
            self._observer.on_pulses(out.token, sent_q)
        with self.s.lock:
            self.s.sent += 1
            self.s.unacked = self._window.unacked_targets
            if sent_q == (0, 0, 0, 0):
                # Outputs off: confirmed once the board answers this frame or a later one with
                # its outputs off (native: a TELEM; the others: the reply to its query).
                self.s.off_token, self.s.off_confirmed = out.token, False
            if sent_q is not None:
                self.s.sent_q = sent_q
                if out.token is not None:
                    self.s.q_by_token[out.token] = sent_q
                    if len(self.s.q_by_token) > _PENDING_TOKENS:
                        self.s.q_by_token.pop(next(iter(self.s.q_by_token)))

    def _flush(self, link: Wire) -> None:
        self._stage = "write"
        n = link.write_some(self._pending)
        self._pending = self._pending[n:]

    def _lost(self, reason: str) -> None:
        if self._observer is not None:
            self._observer.on_event("WARN", f"link lost: {reason}")
        driver = self.s.driver
        with self.s.lock:
            # One step for status(): the link is down, disarmed, with the reason.
            self.s.link_up = self.s.ready = False
            if driver is not None:
                self.s.old_decode_errors += driver.decode_errors
            self.s.driver = None
            self.s.armed = self.s.arm_pending = self.s.off_pending = False
            self.s.error = reason
            self.s.telem = None
            self.s.sent_q = self.s.settled_q = None
            self.s.rtts.clear()
            self.s.unacked = 0
        self._handshake = None
        self._detach()
        self._pending = b""
        self._next_reopen = time.monotonic() + self._reconnect_s

    def _reopen(self) -> bool:
        with self.s.lock:
            protocol, cal = self.s.protocol, self.s.cal
        if protocol is None or cal is None:
            return False
        driver = make_driver(protocol, cal.limits, rate_hz=self._rate_hz)
        try:
            link = self._opener()
        except HardwareError as exc:
            with self.s.lock:
                self.s.error = str(exc)
            return False
        self._attach(link, driver, reconnect=True)
        return True

    def _enter_fault(self, exc: Exception) -> None:
        reason = f"{self._stage}: {type(exc).__name__}: {_one_line(exc)}"
        off = self._emergency_off()
        if self._observer is not None:
            self._observer.on_event(
                "ERROR", f"FAULT: {reason}; outputs {'off' if off else 'NOT confirmed off'}"
            )
        with self.s.lock:
            self.s.fault = reason
            self.s.fault_off = off
            self.s.armed = self.s.arm_pending = self.s.off_pending = False
            self.s.ready = False
        self._alive = False
        self._detach()
        # A connect() waiting for the handshake learns of the fault at once.
        self._first_done.set()

    def _emergency_off(self) -> bool:
        """Outputs off, waiting a little for room; True when the frame went out whole."""
        link, driver = self._link, self.s.driver
        with self.s.lock:
            was_on = self.s.outputs_may_be_on()
        if link is None or driver is None:
            return not was_on
        try:
            off = driver.off().data
        except Exception:
            off = self._off_bytes  # made at attach time, when the driver still worked
        # Finish the frame in flight first: cut short, its bytes could join the off frame's.
        if not link.write_all(self._pending + off, within_s=_OFF_WAIT_S):
            return False
        with self.s.lock:
            self.s.sent_q = (0, 0, 0, 0)
        return True

    def _shutdown(self, *, hold: bool) -> None:
        link, driver = self._link, self.s.driver
        if link is not None and driver is not None and not hold:
            with self.s.lock:
                was_on = self.s.armed or self.s.sent_q not in (None, (0, 0, 0, 0))
            if was_on:
                # Best effort, never waiting: a board that is not reading has its watchdog.
                with contextlib.suppress(Exception):
                    link.write_some(self._pending + driver.off().data)
        elif link is not None and self._pending:
            with contextlib.suppress(Exception):
                link.write_some(self._pending)  # the last frame, whole
        self._detach()
        with self.s.lock:
            self.s.driver = None


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
