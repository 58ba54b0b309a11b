"""``companion serve``: the onboard service. One asyncio task tree that owns the link to the
flight controller, keeps the vehicle's state (:mod:`companion.service.state`) and smooths every
mission a ground station uploads (:mod:`companion.service.mission_sync`).

Change detection (docs/serve.md): the companion's link sees none of a ground station's
transfer on another link, only ``MISSION_CURRENT.total`` changing (or ``mission_id`` where the
autopilot has opaque ids). A change of either starts a check (once the total has been still
for ``settle_s``: a ground station's upload in progress keeps changing it); the mission is also
downloaded and compared with the state directory's records on start, after every reconnect,
after an autopilot reboot (its boot time going back) and every ``check_interval_s`` while
disarmed, so a same-length re-upload is found too. Our own upload is recognised from its
read-back copy and never processed.

Structure: :meth:`Service.run` is the supervisor loop; it connects (with backoff), reconciles
(an interrupted upload restored, the mission checked), says ``READY=1``, then runs one check at
a time as a task while it keeps beating (up to ``check_timeout_s`` of one check: a check
running longer is hung). The watchdog task pings systemd only while those beats are recent,
so a hung supervisor or check stops the pings. Planners (``planners``: async functions of
the :class:`~companion.service.state.StateFeed`) run beside it. SIGTERM or SIGINT
(:meth:`Service.request_stop`) sets the stop event: the check in progress gets
``STOP_GRACE_S`` to finish, then is cancelled. Cancelled during a write, the write is rolled
back (:func:`~companion.link.safe_write.safe_push`: the backup written again and verified,
within ``ROLLBACK_S``), and the log, ``status.json`` and a STATUSTEXT say what the vehicle
holds; a second signal cuts short what is in progress (the grace, or the rollback, which then
says what is known). Planners are cancelled while the link is still open, so the replanner's
write ahead is rolled back the same way. :meth:`Service.exit_status` is 0 when the vehicle
holds a verified mission, 4 when a rollback failed, 128 + the first signal's number when a
second signal stopped it (the pending records then make the next start restore it). Every
task is cancelled and awaited with a timeout, and any that will not end are named in the
log.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import signal
from collections import Counter, deque
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, replace
from enum import Enum, auto
from pathlib import Path

from companion.errors import CompanionError, InputError, Interrupted, LinkError
from companion.link.connection import MAV_TYPE_ONBOARD_CONTROLLER, MavlinkLink, VehicleInfo
from companion.link.safe_write import Changed, NotAhead
from companion.link.session import dialect_of
from companion.mission.messages import SEVERITY_INFO, SEVERITY_WARNING, StatusText
from companion.mission.obstacle_field import environment_from_files
from companion.planning.avoidance import Environment
from companion.service.config import Policy, ServeConfig
from companion.service.heading_watch import HeadingWatch
from companion.service.mission_sync import (
    Action,
    Records,
    SyncOptions,
    ahead_refusal,
    checksum,
    pull_mission,
    recover_pending,
    sync_mission,
)
from companion.service.notify import Notifier, watchdog_interval_s
from companion.service.state import (
    STATE_MESSAGES,
    Decision,
    StateFeed,
    StatusRecord,
    VehicleState,
    read_status,
    updated,
    utc_now,
)
from companion.service.state_lock import hold_state_dir

Planner = Callable[[StateFeed], Awaitable[None]]

STOP_GRACE_S = 0.6       #: a check in progress may finish within this after SIGTERM
ROLLBACK_S = 60.0        #: then a write it was cancelled in is rolled back within this
TASK_EXIT_S = 0.5        #: then every task must have ended within this
RETRY_S = 1.0            #: a check the vehicle refused is tried again after this
#: a check's download waits this long for the vehicle to finish receiving an upload (a
#: ground station's: it answers DENIED meanwhile); the settle time need not cover it
BUSY_WAIT_S = 30.0
#: no check starts while this daemon's link writes, nor this long after (the replanner's
#: rewrite is appends, a partial write, a read-back and MISSION_SET_CURRENT: its appends move
#: MISSION_CURRENT.total, and a check's download between them would hold the rewrite up)
OWN_WRITE_HOLD_S = 1.0
BEAT_S = 0.25            #: the supervisor's longest wait between beats
#: The most silence of the vehicle one gap between two of the daemon's own looks at the link
#: counts for (:class:`Attended`): a loop late by seconds (a starved CPU, a long callback) has
#: not been listening, and the heartbeats sent meanwhile wait unread in the socket.
LOOK_GAP_S = 2 * BEAT_S
STATUS_EVERY_S = 10.0    #: status.json is rewritten at least this often while connected
BACKOFF_S = (0.5, 30.0)  #: reconnect delay, first and largest (doubling)
#: Decisions kept in ``status.json`` (newest last) and errors.
KEEP_ERRORS = 5

log = logging.getLogger("companion.serve")


class Attended:
    """A clock of the time the daemon was there to hear the vehicle: event loop time in which
    a gap between two readings counts for at most ``gap_s``. The link watchdog measures the
    vehicle's silence on it, so a loop that comes back late (it was starved or blocked: nothing
    was read meanwhile, the heartbeats wait in the socket) finds the link silent for at most
    ``gap_s`` more, and reads what is waiting before it could find it dead; a vehicle that
    stopped sending is found so after ``link_timeout_s`` of looks, as before."""

    def __init__(self, now_s: float, gap_s: float) -> None:
        self.gap_s = gap_s
        self._last = now_s
        self._t = 0.0

    def read(self, now_s: float) -> float:
        self._t += min(max(0.0, now_s - self._last), self.gap_s)
        self._last = max(self._last, now_s)
        return self._t


def environment_of(config: ServeConfig) -> Environment | None:
    """The obstacle fields' buildings and fences (``None``: none configured)."""
    return environment_from_files(config.obstacle_fields) if config.obstacle_fields else None


async def shutdown(tasks: Sequence[asyncio.Task], timeout_s: float) -> list[str]:
    """Cancel ``tasks`` (in reverse of start-up), wait up to ``timeout_s`` for them; the names
    of those still running."""
    for t in reversed(tasks):
        t.cancel()
    if not tasks:
        return []
    _, pending = await asyncio.wait(tasks, timeout=timeout_s)
    for t in tasks:
        if t.done() and not t.cancelled() and t.exception() is not None and \
                not isinstance(t.exception(), Interrupted):  # (said by the service)
            log.error("task %s ended with %r", t.get_name(), t.exception())
    return sorted(t.get_name() for t in pending)


async def wait_event(event: asyncio.Event, timeout_s: float) -> bool:
    """Wait up to ``timeout_s`` for ``event``; whether it is set. Unlike ``asyncio.wait_for``
    before Python 3.12, never swallows a cancellation that comes as the event is set."""
    if event.is_set():
        return True
    waiter = asyncio.ensure_future(event.wait())
    try:
        await asyncio.wait({waiter}, timeout=max(0.0, timeout_s))
    finally:
        waiter.cancel()
    return event.is_set()


def statustext(report_doc: dict, original_items: int) -> str:
    """The one-line STATUSTEXT of a smoothing (ASCII, 50 characters at most), e.g.
    ``companion: 12 -> 143 items, g1x5 loopx1, verified``."""
    kinds = Counter(k for k in report_doc.get("kinds", []) if k != "straight")
    short = {"gamma1": "g1", "gamma2": "g2", "loop": "loop", "simple": "arc"}
    parts = " ".join(f"{short.get(k, k)}x{n}" for k, n in sorted(kinds.items()))
    head = f"companion: {original_items} -> {report_doc['uploaded_items']} items"
    text = f"{head}, {parts}, verified" if parts else f"{head}, verified"
    return text if len(text) <= 50 else f"{head}, verified"


class StopPhase(Enum):
    """Where the stop of a check in progress is (:class:`CheckStop`)."""

    RUNNING = auto()  #: no stop asked
    GRACE = auto()  #: a stop asked: the check may finish within ``STOP_GRACE_S``
    ROLLING_BACK = auto()  #: cancelled: a write in progress is rolled back within ``ROLLBACK_S``
    CUT = auto()  #: the rollback cancelled too (a signal, or past ``ROLLBACK_S``): final


@dataclass
class CheckStop:
    """The stop of one check in progress, sans I/O (as ``mission/protocol.py`` keeps a
    transfer's state): running → grace → rolling back → cut. :meth:`step` is told the time,
    whether the service is stopping and whether a further signal came since the last step; it
    returns the phase just entered where the caller must cancel the check (rolling back: the
    check is cancelled, a write rolls back; cut: the rollback is cancelled and says what is
    known), else None. A signal cuts the phase it finds short: the grace (the rollback starts
    at once) or the rollback; in the last phase nothing more happens."""

    grace_s: float = STOP_GRACE_S
    rollback_s: float = ROLLBACK_S
    phase: StopPhase = StopPhase.RUNNING
    since: float = 0.0  #: when the phase began (loop time)

    @property
    def cancelled(self) -> bool:
        """The stop has cancelled the check (what runs now is its rollback, or what it says)."""
        return self.phase in (StopPhase.ROLLING_BACK, StopPhase.CUT)

    def step(self, now: float, stopping: bool, cut: bool) -> StopPhase | None:
        if self.phase is StopPhase.RUNNING:
            if not stopping:
                return None
            self._enter(StopPhase.GRACE, now)
        if self.phase is StopPhase.GRACE and (cut or now - self.since > self.grace_s):
            return self._enter(StopPhase.ROLLING_BACK, now)
        if self.phase is StopPhase.ROLLING_BACK and (cut or now - self.since > self.rollback_s):
            return self._enter(StopPhase.CUT, now)
        return None

    def _enter(self, phase: StopPhase, now: float) -> StopPhase:
        self.phase, self.since = phase, now
        return phase


class Service:
    """The daemon (see the module docstring); ``run(stop)`` until ``stop`` is set."""

    def __init__(self, config: ServeConfig, *, notifier: Notifier | None = None,
                 planners: Sequence[Planner] = (), messages: frozenset[str] = frozenset()):
        """``messages``: message types the planners read besides the state's
        (:data:`~companion.service.state.STATE_MESSAGES`); the link decodes no others."""
        self.config = config
        self.notifier = notifier or Notifier("")
        self.planners = list(planners)
        if config.replanner:
            from companion.service.replanning import TrafficReplanning

            self.planners.append(TrafficReplanning(self))
        self.messages = messages
        self.feed = StateFeed()
        self.environment = environment_of(config)
        self.key = config.signing_key()
        self.decisions: Counter[str] = Counter()
        self.last_decision: Decision | None = None
        self.last_check: dict[str, str] = {}
        self.checks = 0
        self.check_reasons: Counter[str] = Counter()
        self.errors: list[str] = []
        self.link_state = "connecting"
        self.reconnects = 0
        self.ready = False
        self.beat_s = 0.0
        self._reasons: list[str] = []
        self._wake = asyncio.Event()
        self._link: MavlinkLink | None = None
        self._vehicle: VehicleInfo | None = None
        self._seen: str | None = None       # checksum of a mission decided on (not ours)
        self._deferred: str | None = None   # checksum of a mission deferred (armed)
        self._ours_noted: str | None = None
        self._restart_link = False
        self._replan_ours = False
        #: the launch heading our upload on the vehicle was planned for (None: the vehicle
        #: does not hold our upload of a mission with a takeoff at home)
        self._planned_heading: dict | None = None
        self._heading_watch = HeadingWatch(config.heading_replan_deg or 180.0,
                                           config.heading_hold_s)
        self._replan_heading: float | None = None  # the settled heading a re-plan is for
        self._heard = False
        self._settle_until_s = 0.0  # a ground station's upload still changing the total
        self._progress: deque[tuple[float, int]] = deque(maxlen=8)  # (time, current item)
        self._check_s = 0.0      # how long the last check took
        self._extra_lead = 0     # more items kept after a write ahead came too late
        self._status_written_s = 0.0
        self._last_said_s = -1e9
        self._started_utc = utc_now()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._attended = Attended(0.0, LOOK_GAP_S)  # (started with the loop: run)
        self._heard_at: float | None = None  # the last heartbeat, on self._attended
        self.signals: list[int] = []  #: the stop signals received, in order
        self.interrupted: Interrupted | None = None  #: a write the stop cancelled
        self._planner_tasks: list[asyncio.Task] = []
        self._cuts = 0  #: signals after the first: each cuts short what is in progress
        self._adopt_previous_status()

    @property
    def link(self) -> MavlinkLink | None:
        """The link to the vehicle while connected (planners write through it)."""
        return self._link

    @property
    def vehicle(self) -> VehicleInfo | None:
        return self._vehicle

    # --- state directory ------------------------------------------------------------------------
    @property
    def state_dir(self) -> Path:
        return self.config.state_dir

    def _adopt_previous_status(self) -> None:
        """A restart keeps the counts, and a mission already decided on stays decided."""
        try:
            old = read_status(self.state_dir)
        except InputError as e:
            log.warning("ignoring the previous status record: %s", e)
            return
        if old is None:
            return
        self.decisions.update(old.decisions)
        self.last_decision = old.last_decision
        d = old.last_decision
        if d is not None and d.action in (Action.NOTHING_TO_SMOOTH.value, "off"):
            self._seen = d.checksum

    def write_status(self, *, durable: bool = True) -> None:
        """``status.json`` now; ``durable`` (fsync) unless it only refreshes what the vehicle
        is doing (decisions and errors are always written durably when they happen)."""
        s = self.feed.state
        vehicle = {k: v for k, v in (
            ("system", s.system), ("armed", s.armed), ("custom_mode", s.custom_mode),
            ("in_auto", s.in_auto), ("lat_deg", s.lat_deg), ("lon_deg", s.lon_deg),
            ("alt_amsl_m", s.alt_amsl_m), ("mission_total", s.mission_total),
            ("current_seq", s.current_seq), ("traffic", len(s.traffic))) if v is not None}
        mission = s.mission
        record = StatusRecord(
            pid=os.getpid(), started_utc=self._started_utc, updated_utc=utc_now(),
            link=self.config.connect, link_state=self.link_state, reconnects=self.reconnects,
            vehicle=vehicle, mission_items=None if mission is None else len(mission),
            mission_checksum=None if mission is None or self._vehicle is None else
            checksum(mission, dialect_of(self._vehicle)),
            last_decision=self.last_decision, last_check=self.last_check,
            checks=self.checks, check_reasons=dict(self.check_reasons),
            decisions=dict(self.decisions),
            errors=tuple(self.errors[-KEEP_ERRORS:]),
            launch_heading=self._heading_status())
        if self._loop is not None:
            self._status_written_s = self._loop.time()
        try:
            record.write(self.state_dir, durable=durable)
        except OSError as e:
            log.error("cannot write %s: %s", self.state_dir / "status.json", e)

    def _heading_status(self) -> dict:
        """``status.json``'s ``launch_heading``: what our upload was planned for, the vehicle's
        heading now and what the watch is doing."""
        if self._planned_heading is None:
            return {}
        watch = self._heading_watch.describe(self._planned_heading["deg"]) \
            if self.config.heading_replan_deg else \
            {"watch": "off (heading_replan_deg)"}
        return {"planned": self._planned_heading, **watch}

    def decide(self, action: str, reason: str, items: int, ck: str, detail: str = "") -> None:
        self.last_decision = Decision(utc_now(), action, reason, items, ck, detail)
        self.decisions[action] += 1
        log.info("decision %s (%s): %d items %s %s", action, reason, items, ck, detail)
        self.write_status()

    def error(self, text: str) -> None:
        log.error("%s", text)
        self.errors = [*self.errors[-(KEEP_ERRORS - 1):], f"{utc_now()} {text}"]
        self.write_status()

    # --- messages from the vehicle --------------------------------------------------------------
    def want_check(self, reason: str) -> None:
        if reason not in self._reasons:
            self._reasons.append(reason)
        self._wake.set()

    def _on_message(self, m: object) -> None:
        assert self._loop is not None
        old = self.feed.state
        new = updated(old, m, self._loop.time())
        if new is old:
            return
        if new.heard_s != old.heard_s and new.heard_s is not None:
            self._heard_at = self._attended.read(new.heard_s)
        if new.current_seq != old.current_seq and new.current_seq is not None:
            self._progress.append((self._loop.time(), new.current_seq))
        if old.mission_total is not None and new.mission_total != old.mission_total:
            self._settle_until_s = self._loop.time() + self.config.settle_s
            self.want_check("total-changed")
        if old.mission_id is not None and new.mission_id != old.mission_id:
            self.want_check("mission-id-changed")
        if old.time_boot_ms is not None and new.time_boot_ms is not None and \
                new.time_boot_ms + 1000 < old.time_boot_ms:
            self.want_check("autopilot-reboot")
        if self._deferred is not None and (old.armed and not new.armed or
                                           old.in_auto and not new.in_auto):
            self.want_check("disarmed" if old.armed and not new.armed else "left-auto")
        self.feed.publish(new)
        if new.time_boot_ms != old.time_boot_ms or new.armed != old.armed:
            self._watch_heading(new)

    def _watch_heading(self, state: VehicleState) -> None:
        """Feed the heading watch (:mod:`~companion.service.heading_watch`); once the heading
        has settled away from the one our upload was planned for, check and re-plan."""
        if self.config.heading_replan_deg is None:
            return
        planned = None if self._planned_heading is None else self._planned_heading["deg"]
        settled = self._heading_watch.observe(state, planned)
        if settled is None:
            return
        log.info("the vehicle has turned on the ground: heading %.0f° for %.1f s, our upload "
                 "was planned for a launch at %.0f°: re-planning", settled,
                 self._heading_watch.held_s, planned)
        self._replan_heading = settled
        self.want_check("heading")

    def lead_items(self) -> int:
        """Items the plane will pass while a check plans and writes: its pace over the last
        items (items per second) times the last check's duration, plus what late writes
        taught. The items up to the current one plus these are kept as they are."""
        p = self._progress
        pace = 0.0
        if len(p) >= 2 and p[-1][1] > p[0][1] and p[-1][0] > p[0][0]:
            pace = (p[-1][1] - p[0][1]) / (p[-1][0] - p[0][0])
        return math.ceil(pace * self._check_s) + self._extra_lead

    def say(self, text: str, severity: int = SEVERITY_INFO, *, force: bool = False) -> None:
        """A STATUSTEXT to the ground station, at most one per ``statustext_interval_s``
        (``force``: sent all the same, e.g. the replanner's one per decision)."""
        assert self._loop is not None
        now = self._loop.time()
        if self._link is None or not force and \
                now - self._last_said_s < self.config.statustext_interval_s:
            log.debug("statustext not sent (rate limit): %s", text)
            return
        self._last_said_s = now
        with contextlib.suppress(LinkError):
            self._link.send(StatusText(text[:50], severity))

    # --- stop -----------------------------------------------------------------------------------
    def request_stop(self, signum: int, stop: asyncio.Event) -> None:
        """SIGTERM/SIGINT: the first stops the service (the check in progress gets
        ``STOP_GRACE_S``, then a write is rolled back); each later one cuts short what is in
        progress (the grace, or the rollback, which then says what is known)."""
        self.signals.append(signum)
        if len(self.signals) > 1:
            self._cuts += 1
            log.warning("signal %d again: cutting short what is in progress", signum)
        stop.set()

    def exit_status(self) -> int:
        """0 unless a stop left the vehicle's mission not known: 128 + the first signal's
        number when a later signal stopped the rollback, 4 when the rollback failed."""
        e = self.interrupted
        if e is None or e.verified:
            return 0
        return 128 + self.signals[0] if self._cuts else 4

    def _stopped_during_write(self, e: Interrupted, reason: str) -> None:
        signum = self.signals[0] if self.signals else e.signum
        e = Interrupted(f"stopped by {signal.Signals(signum).name} {e}", signum,
                        verified=e.verified)
        self.interrupted = e
        (log.warning if e.verified else log.error)("%s", e)
        self.say("companion: stopped mid-upload, " +
                 ("old verified" if e.verified else "NOT VERIFIED, see status"),
                 SEVERITY_INFO if e.verified else SEVERITY_WARNING, force=True)
        self.decide("interrupted", reason, 0, "", str(e))

    # --- reload ---------------------------------------------------------------------------------
    def reload(self, config: ServeConfig) -> None:
        """Use ``config`` from now on (SIGHUP); a new link or ids reconnect. The state
        directory is the one this process holds (:func:`hold_state_dir`): a new one is an
        :class:`InputError` (the caller keeps the running configuration)."""
        if config.state_dir != self.config.state_dir:
            raise InputError(f"cannot change from {self.config.state_dir} while serving "
                             "(restart companion serve to use another)", field="state_dir")
        environment = environment_of(config)
        key = config.signing_key()
        relink = (config.connect, config.system_id, config.component_id, key) != \
            (self.config.connect, self.config.system_id, self.config.component_id, self.key)
        self.config, self.environment, self.key = config, environment, key
        self._heading_watch = HeadingWatch(config.heading_replan_deg or 180.0,
                                           config.heading_hold_s)
        self._seen = None  # new settings: a mission decided on may now be smoothed,
        self._replan_ours = True  # and ours is planned again if its settings have changed
        log.info("configuration reloaded%s", " (reconnecting)" if relink else "")
        if relink:
            self._restart_link = True
        self.want_check("reload")

    def _silent_s(self) -> float | None:
        """How long the vehicle's heartbeat has been silent while this daemon listened
        (:class:`Attended`: its own late looks count little); None: not heard."""
        assert self._loop is not None
        if self._heard_at is None:
            return None
        return self._attended.read(self._loop.time()) - self._heard_at

    def _link_alive(self) -> bool:
        silent = self._silent_s()
        return silent is not None and silent < self.config.link_timeout_s

    # --- the supervisor -------------------------------------------------------------------------
    def _beat(self) -> None:
        assert self._loop is not None
        self.beat_s = self._loop.time()

    async def _pause(self, stop: asyncio.Event, seconds: float) -> None:
        """Wait ``seconds`` (or until stop), beating."""
        assert self._loop is not None
        end = self._loop.time() + seconds
        while not stop.is_set() and self._loop.time() < end:
            self._beat()
            await wait_event(stop, min(BEAT_S, end - self._loop.time()))

    async def _watchdog(self, interval_s: float) -> None:
        assert self._loop is not None
        while True:
            await asyncio.sleep(interval_s)
            if self._loop.time() - self.beat_s < interval_s:
                self.notifier.notify("WATCHDOG=1")
            else:
                log.warning("main loop silent for %.1f s: no watchdog ping",
                            self._loop.time() - self.beat_s)

    async def run(self, stop: asyncio.Event) -> None:
        """Serve until ``stop`` is set; everything started is unwound in reverse order."""
        self._loop = asyncio.get_running_loop()
        self._attended = Attended(self._loop.time(), LOOK_GAP_S)
        self._beat()
        async with contextlib.AsyncExitStack() as stack:
            stack.enter_context(hold_state_dir(self.state_dir, "companion serve"))
            self.write_status()
            stack.callback(self._stopped)
            stack.callback(self.notifier.notify, "STOPPING=1")
            tasks: list[asyncio.Task] = []
            stack.push_async_callback(self._stop_tasks, tasks)
            interval = watchdog_interval_s()
            if interval is not None and self.notifier.enabled:
                tasks.append(asyncio.create_task(self._watchdog(interval), name="watchdog"))
            self._planner_tasks = [asyncio.create_task(p(self.feed),
                                                       name=f"planner-{getattr(p, '__name__', i)}")
                                   for i, p in enumerate(self.planners)]
            tasks += self._planner_tasks
            await self._supervise(stop)

    async def _stop_planners(self) -> None:
        """On stop, while the link is still open: cancel the planners; one in the middle of a
        write ahead (the replanner's) rolls it back and verifies it first (within
        ``ROLLBACK_S``), and what it says of the vehicle is kept as the stop's."""
        tasks = [t for t in self._planner_tasks if not t.done()]
        for t in tasks:
            t.cancel()
        if not tasks:
            return
        _, pending = await asyncio.wait(tasks, timeout=TASK_EXIT_S)
        if pending:
            log.warning("stopping: waiting up to %g s for %s (a write rolling back)",
                        ROLLBACK_S, ", ".join(sorted(t.get_name() for t in pending)))
            await asyncio.wait(pending, timeout=ROLLBACK_S)
        for t in tasks:
            if t.done() and not t.cancelled() and isinstance(t.exception(), Interrupted):
                self._interrupted_by(t, t.get_name())

    async def _stop_tasks(self, tasks: list[asyncio.Task]) -> None:
        left = await shutdown(tasks, TASK_EXIT_S)
        if left:
            log.error("tasks still running at exit: %s", ", ".join(left))

    def _stopped(self) -> None:
        self.link_state = "stopped"
        self.write_status()

    async def _supervise(self, stop: asyncio.Event) -> None:
        """Connect, serve, and on link loss reconnect with backoff, until ``stop``."""
        backoff = BACKOFF_S[0]
        while not stop.is_set():
            self._heard = False
            try:
                await self._session(stop)
            except (LinkError, OSError) as e:
                self.error(f"link {self.config.connect}: {e}")
            if stop.is_set():
                break
            connected = self._heard
            self.link_state = "lost" if connected or self.ready else "connecting"
            self.feed.publish(replace(self.feed.state, connected=False))
            self.reconnects += 1
            self.write_status()
            backoff = BACKOFF_S[0] if connected else min(2 * backoff, BACKOFF_S[1])
            log.info("reconnecting to %s in %.1f s", self.config.connect, backoff)
            await self._pause(stop, backoff)

    async def _session(self, stop: asyncio.Event) -> None:
        """One connection: until the link is lost (``LinkError``), reload asks for a new one
        or ``stop``; ``_heard`` says whether the vehicle was heard."""
        cfg = self.config
        assert self._loop is not None
        self._restart_link = False
        async with MavlinkLink(cfg.connect, source_system=cfg.system_id,
                               source_component=cfg.component_id, key=self.key,
                               heartbeat_type=MAV_TYPE_ONBOARD_CONTROLLER,
                               on_message=self._on_message,
                               decode=STATE_MESSAGES | self.messages) as link:
            end = self._loop.time() + cfg.link_timeout_s
            while link.vehicle is None:
                if stop.is_set():
                    return
                if self._loop.time() > end:
                    raise LinkError(f"no vehicle heartbeat within {cfg.link_timeout_s:g} s")
                self._beat()
                with contextlib.suppress(LinkError):
                    await link.wait_vehicle(BEAT_S)
            vehicle = link.vehicle
            self._heard = True
            self._link, self._vehicle = link, vehicle
            self.feed.publish(replace(self.feed.state, heard_s=self._loop.time()))
            self._heard_at = self._attended.read(self._loop.time())
            self.link_state = "up"
            log.info("vehicle %d/%d on %s", vehicle.system, vehicle.component, cfg.connect)
            try:
                self.want_check("start" if not self.ready else "reconnect")
                await self._loop_body(link, vehicle, stop)
                if stop.is_set():
                    await self._stop_planners()
            finally:
                self._link = None

    async def _loop_body(self, link: MavlinkLink, vehicle: VehicleInfo,
                         stop: asyncio.Event) -> None:
        assert self._loop is not None
        last_check = self._loop.time()
        while not stop.is_set() and not self._restart_link:
            self._beat()
            now = self._loop.time()
            s = self.feed.state
            silent = self._silent_s()
            if silent is not None and silent > self.config.link_timeout_s:
                raise LinkError(f"no heartbeat for {silent:.1f} s")
            if not s.armed and now - last_check >= self.config.check_interval_s:
                self.want_check("periodic")
            if now - self._status_written_s >= STATUS_EVERY_S:  # position, modes for status
                self.write_status(durable=False)
            ready_at = max(self._settle_until_s, self._own_write_until(link, now))
            if self._reasons and now >= ready_at:
                reasons, self._reasons = self._reasons, []
                self._wake.clear()
                await self._run_check(link, vehicle, ",".join(reasons), stop)
                last_check = self._loop.time()
                if not self.ready and not stop.is_set():
                    self.ready = True
                    self.notifier.notify("READY=1", f"STATUS=serving {self.config.connect}")
                    log.info("ready: link up, state reconciled")
                continue
            self._wake.clear()  # wanted but not settled yet: wait for the settle time
            timeout = BEAT_S if not self._reasons else min(BEAT_S, max(0.0, ready_at - now))
            await wait_event(self._wake, timeout)

    @staticmethod
    def _own_write_until(link: MavlinkLink, now: float) -> float:
        """When a check may start as far as this daemon's own writes go (see
        :data:`OWN_WRITE_HOLD_S`); while one runs, a beat from now."""
        if link.writing:
            return now + BEAT_S
        return 0.0 if link.wrote_at is None else link.wrote_at + OWN_WRITE_HOLD_S

    async def _run_check(self, link: MavlinkLink, vehicle: VehicleInfo, reason: str,
                         stop: asyncio.Event) -> None:
        """One check as a task, beating while it runs; on stop it has ``STOP_GRACE_S``."""
        assert self._loop is not None
        task = asyncio.create_task(self.check(link, vehicle, reason), name="check")
        stopping = CheckStop()
        cuts = self._cuts
        started = self._loop.time()
        try:
            while not task.done():
                now = self._loop.time()
                if now - started < self.config.check_timeout_s or stopping.cancelled:
                    self._beat()  # past the timeout the check is hung: let the watchdog see it
                if not self._link_alive():
                    task.cancel()
                    await asyncio.wait({task})
                    self._interrupted_by(task, reason)
                    raise LinkError(f"no heartbeat for {self.config.link_timeout_s:g} s during "
                                    f"a check ({reason}); it was cancelled")
                cut, cuts = self._cuts > cuts, self._cuts
                entered = stopping.step(now, stop.is_set(), cut)
                if entered is StopPhase.ROLLING_BACK:
                    task.cancel()
                    log.warning("stopping: the check in progress was cancelled (a write in "
                                "progress is rolled back and verified)")
                elif entered is StopPhase.CUT:
                    task.cancel()  # the rollback stops and says what is known
                    log.error("stopping: the rollback was %s", "cut short by a signal" if cut
                              else f"not done within {ROLLBACK_S:g} s")
                await asyncio.wait({task}, timeout=BEAT_S)
        finally:  # the supervisor itself cancelled: the check goes with it
            task.cancel()
        await asyncio.wait({task})  # (a cancellation of the supervisor still reaches it)
        if task.cancelled() or self._interrupted_by(task, reason):
            return
        try:
            task.result()
        except LinkError as e:
            if not self._link_alive():
                raise
            # the vehicle answers but refused (e.g. DENIED: a ground station's upload is
            # in progress, which is what changed MISSION_CURRENT.total): try again soon
            self.error(f"check ({reason}) failed, retrying in {RETRY_S:g} s: {e}")
            self._loop.call_later(RETRY_S, self.want_check, "retry")
        except CompanionError as e:  # bad obstacle file, infeasible plan: say, go on
            self.error(f"check ({reason}): {e}")

    def _interrupted_by(self, task: asyncio.Task, reason: str) -> bool:
        """Whether the (ended) check was a write the stop cancelled; if so, said and kept."""
        if task.cancelled() or not isinstance(task.exception(), Interrupted):
            return False
        e = task.exception()
        assert isinstance(e, Interrupted)
        self._stopped_during_write(e, reason)
        return True

    # --- one check ------------------------------------------------------------------------------
    async def check(self, link: MavlinkLink, vehicle: VehicleInfo, reason: str) -> None:
        """Recover an interrupted upload, download the mission, decide and act."""
        self.checks += 1
        self.check_reasons.update(reason.split(","))
        self.last_check = {"utc": utc_now(), "reason": reason, "result": "running"}
        assert self._loop is not None
        t0 = self._loop.time()
        result = await self._check(link, vehicle, reason)
        self._check_s = self._loop.time() - t0
        self.last_check = {**self.last_check, "result": result, "took_s": f"{self._check_s:.2f}"}
        self.write_status(durable=False)

    async def _check(self, link: MavlinkLink, vehicle: VehicleInfo, reason: str) -> str:
        cfg = self.config
        dialect = dialect_of(vehicle)
        recovered = await recover_pending(link, vehicle, self.state_dir, cfg.attempts)
        if recovered is not None:
            log.warning("%s", recovered)
            self.say("companion: interrupted upload recovered", SEVERITY_WARNING)
            self.decide("restored", reason, 0, "", recovered)
        pulled = await pull_mission(link, cfg.attempts, busy_s=BUSY_WAIT_S)
        self.feed.publish(replace(self.feed.state, mission=pulled))
        ck = checksum(pulled, dialect)
        records = Records.of(self.state_dir, vehicle.system)
        state = self.feed.state
        flying = state.armed and state.in_auto
        replan = self._replan_ours and not flying  # ours is never re-planned in flight
        self._replan_ours = self._replan_ours and not replan
        # turned on the ground: re-planned only while disarmed (else dropped: the watch asks
        # again once it is disarmed and the heading has held)
        turned, self._replan_heading = self._replan_heading, None
        if turned is not None and "heading" not in reason.split(","):
            reason += ",heading"  # asked while this check was on its way: it is its re-plan
        replan = replan or turned is not None and not state.armed
        ours = records.is_ours(pulled, dialect)
        self._planned_heading = records.planned_heading() if ours else None
        if ours and not replan:
            if self._ours_noted != ck:
                self._ours_noted = ck
                self.decide(Action.OURS.value, reason, len(pulled), ck,
                             "the vehicle has our verified upload")
            return "ours"
        self._ours_noted = None
        if ck == self._seen and not (ours and replan):  # ours asked again: a turn, a reload
            return "decided before"
        if cfg.policy is Policy.OFF:
            self._seen = ck
            self.decide("off", reason, len(pulled), ck, "policy off: not smoothed")
            return "off"
        why = "armed: smoothed once disarmed" if state.armed and \
            cfg.policy is Policy.DISARMED_ONLY else None
        lead = self.lead_items()
        if why is None and flying and state.current_seq is not None:
            refused = ahead_refusal(pulled, min(state.current_seq + lead, len(pulled) - 2))
            if refused is not None:
                why = f"armed in AUTO at item {state.current_seq}, {refused}: smoothed once " \
                      "out of AUTO"
        if why is not None:
            if self._deferred != ck:
                self._deferred = ck
                self.decide("deferred", reason, len(pulled), ck, why)
                self.say("companion: new mission, smoothed once " +
                         ("disarmed" if cfg.policy is Policy.DISARMED_ONLY else "out of AUTO"))
            return "deferred"
        self._deferred = None
        options = SyncOptions(cfg.sensor_range_m, cfg.chord_m, cfg.capacity, cfg.attempts,
                              self.environment, forecast=False,  # not on the way to verified
                              replan_heading_deg=cfg.heading_replan_deg)
        try:
            report = await sync_mission(
                link, vehicle, self.state_dir, options, pulled=pulled,
                flying=(lambda: self.feed.state.current_seq) if flying else None,
                lead=lead)
        except Interrupted:  # the stop cancelled the write: rolled back (_run_check says)
            raise
        except NotAhead as e:  # the plane reached the first item to write: plan again
            self._extra_lead = 2 * self._extra_lead + 1
            self.error(f"check ({reason}): {e}; planning again in {RETRY_S:g} s, "
                        f"{self.lead_items()} items further ahead")
            self._loop.call_later(RETRY_S, self.want_check, "retry")
            return "passed"
        except Changed as e:  # a ground station wrote it while it was planned: that one now
            self.error(f"check ({reason}): {e}; checking again")
            self.want_check("changed")
            return "changed"
        except LinkError as e:
            if not self._link_alive():
                raise
            self._seen = ck  # the vehicle answers but will not take it: do not loop on it
            self.decide("error", reason, len(pulled), ck, str(e))
            self.say("companion: upload failed, see status", SEVERITY_WARNING)
            return "error"
        except CompanionError as e:  # cannot be smoothed (capacity, infeasible): left as it is
            self._seen = ck
            self.decide("error", reason, len(pulled), ck, str(e))
            self.say("companion: not smoothed, see status", SEVERITY_WARNING)
            return "error"
        if report.action is Action.OURS:  # asked to re-plan ours: its settings are the same
            return report.action.value
        if report.action is Action.SMOOTHED:
            assert report.uploaded is not None
            self._extra_lead = 0
            self.feed.publish(replace(self.feed.state, mission=report.uploaded))
            self._planned_heading = records.planned_heading()
            text = statustext(report.document, report.document["original_items"])
            turned_to = report.document.get("turned")
            if turned_to is not None:  # "launch heading 135° → 225°"
                log.info("re-planned for the vehicle's new heading: %s", turned_to)
                text = "companion: hdg " + turned_to.removeprefix("launch heading ").replace(
                    "°", "").replace(" → ", "->") + ", re-planned, verified"
            self.say(text)
            ahead = report.document.get("ahead")
            how = "" if ahead is None else \
                f", ahead of item {ahead['current']} (from item {ahead['start']}, " \
                f"{ahead['method']} write)"
            why = "" if turned_to is None else f", re-planned for the {turned_to}"
            self.decide(report.action.value, reason, len(pulled), ck,
                         f"{len(pulled)} -> {len(report.uploaded)} items{how}{why}, verified; "
                         f"backup {report.document['backup']}")
            return report.action.value
        self._seen = ck
        self.decide(report.action.value, reason, len(pulled), ck,
                     "; ".join(report.summary[-2:]))
        return report.action.value
