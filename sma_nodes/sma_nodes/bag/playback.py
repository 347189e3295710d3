"""What ``bag_replay`` plays, when, and how far it may run ahead of its readers; no rclpy here.

* :func:`parse_remaps` -- ``from:=to`` entries;
* :func:`plan_playback` -- topics, remaps, trial and time window of a bag as a
  :class:`PlaybackPlan`, refusing bad input with one line;
* :class:`Timeline` -- the wall time a bag time is due at, under a rate that may
  change, pauses and single steps;
* :func:`replay_profile` and :class:`AckWindow` -- the acknowledgement window:
  a reliable writer may have at most as many unacknowledged messages as its
  history holds (what it can still resend), so the replay waits for
  acknowledgements each time a topic's window is full.

DDS acknowledges a sample when the reader's middleware stores it, not when the
application takes it, so a keep-last reader whose application lags by more
than its history depth still loses the oldest samples; the window cannot see that.
"""

import math
from collections.abc import Iterable
from dataclasses import dataclass

from .errors import BagError
from .reader import Bag

__all__ = [
    "MAX_WINDOW",
    "PlaybackPlan",
    "parse_remaps",
    "plan_playback",
    "Timeline",
    "replay_profile",
    "ack_window",
    "AckWindow",
    "progress_line",
]

#: Largest acknowledgement window (messages per topic): the deepest history a replayed
#: volatile writer is given, so memory stays bounded on long bags.
MAX_WINDOW = 50_000


def parse_remaps(entries: Iterable[str]) -> dict:
    """``{from: to}`` of ``["/a:=/b", ...]``; empty entries are skipped.

    Raises
    ------
    BagError
        On an entry that is not ``from:=to`` with two absolute topic names.
    """
    remaps = {}
    for entry in entries:
        if not entry:
            continue
        source, sep, target = entry.partition(":=")
        if not sep or not _is_topic(source) or not _is_topic(target):
            raise BagError(
                f"remap {entry!r} is not from:=to with two topic names "
                "(e.g. /rig/sensors:=/replay/sensors)"
            )
        if source in remaps:
            raise BagError(f"remap: {source} is remapped twice")
        remaps[source] = target
    return remaps


def _is_topic(name: str) -> bool:
    return (
        name.startswith("/")
        and len(name) > 1
        and not any(c.isspace() for c in name)
        and ":=" not in name
    )


@dataclass(frozen=True)
class PlaybackPlan:
    """One pass of a replay: which topics, under which names, which messages."""

    topics: tuple  # bag topics to publish
    names: dict  # bag topic -> name it is published under
    trial_ids: tuple | None  # trial files to read; None: all
    origin_ns: int  # log time of playback time zero (the start offset point)
    end_ns: int | None  # last log time played (inclusive); None: to the end
    total: int  # messages one pass publishes
    counts: dict  # bag topic -> messages one pass publishes

    def includes(self, log_time_ns: int) -> bool:
        """Whether a message at this log time is in the time window (messages come sorted)."""
        return log_time_ns >= self.origin_ns and (self.end_ns is None or log_time_ns <= self.end_ns)


def plan_playback(
    bag: Bag,
    topics: Iterable[str] = (),
    exclude_topics: Iterable[str] = (),
    remap: Iterable[str] = (),
    trial: int = -1,
    start_offset: float = 0.0,
    playback_duration: float = 0.0,
    clock_hz: float = 0.0,
) -> PlaybackPlan:
    """The plan of a replay of ``bag`` (an opened :class:`~.reader.Bag`).

    Parameters
    ----------
    topics, exclude_topics : sequence of str
        Topics to replay (empty: every topic with messages) and topics left out.
    remap : sequence of str
        ``from:=to`` entries.
    trial : int
        Index into ``bag.trials`` of the one trial file to replay; -1: all.
    start_offset, playback_duration : float
        Seconds from the start of the bag (or trial) to begin at, and to play
        for (0: to the end).
    clock_hz : float
        When > 0 the replay publishes ``/clock`` itself, so the recorded one is left out.

    Raises
    ------
    BagError
        One line for an unknown topic, a malformed remap, a trial index out of
        range, a negative offset or duration, or an offset past the end.
    """
    selected = [t for t in topics if t]
    excluded = [t for t in exclude_topics if t]
    remaps = parse_remaps(remap)
    for kind, names in (("topics", selected), ("exclude_topics", excluded), ("remap", remaps)):
        bag.check_topics(names, f"{kind}: ")
    for name, value in (
        ("start_offset", start_offset),
        ("playback_duration", playback_duration),
        ("clock", clock_hz),
    ):
        if not math.isfinite(value) or value < 0:
            raise BagError(f"{name} must be a finite number >= 0, got {value}")
    files = bag.files
    trial_ids = None
    if trial != -1:
        if not 0 <= trial < len(bag.trials):
            raise BagError(
                f"{bag.directory}: trial {trial} is out of range: the bag has "
                f"{len(bag.trials)} trial(s), 0..{len(bag.trials) - 1} (-1: all)"
            )
        chosen = bag.trials[trial]
        files = [f for f in bag.files if f.trial is chosen]
        trial_ids = (chosen.trial_id,)
    start_ns = min((f.starting_time_ns for f in files), default=bag.starting_time_ns)
    stop_ns = max((f.starting_time_ns + f.duration_ns for f in files), default=start_ns)
    offset_ns = round(start_offset * 1e9)
    if offset_ns > stop_ns - start_ns:
        raise BagError(
            f"start_offset {start_offset} s is past the end of the "
            f"{'trial' if trial_ids else 'bag'} ({(stop_ns - start_ns) / 1e9:.3f} s)"
        )
    played = [
        t
        for t in (selected or bag.topics)
        if t not in excluded and not (clock_hz > 0 and t == "/clock")
    ]
    counts = {t: sum(f.topic_counts.get(t, 0) for f in files) for t in played}
    origin_ns = start_ns + offset_ns
    end_ns = origin_ns + round(playback_duration * 1e9) if playback_duration > 0 else None
    plan = PlaybackPlan(
        tuple(played),
        {t: remaps.get(t, t) for t in played},
        trial_ids,
        origin_ns,
        end_ns,
        sum(counts.values()),
        counts,
    )
    if offset_ns or end_ns is not None:  # count what the window holds
        counts = dict.fromkeys(played, 0)
        for message in bag.messages(topics=played, trials=trial_ids):
            if plan.includes(message.log_time_ns):
                counts[message.topic] += 1
        plan = PlaybackPlan(
            plan.topics, plan.names, trial_ids, origin_ns, end_ns, sum(counts.values()), counts
        )
    return plan


class Timeline:
    """Maps bag time to wall time for a replay at ``rate`` (0: as fast as possible).

    The mapping is anchored at a (wall, bag) pair and re-anchored where the
    rate changes, on pause and resume, and after a message played while paused
    or at rate 0, so timing always continues from the bag time reached.
    """

    def __init__(self, rate: float, paused: bool = False):
        self.rate = rate
        self.paused = paused
        self._wall = 0.0
        self._bag_ns = 0

    def start(self, origin_ns: int, now: float) -> None:
        self._wall, self._bag_ns = now, origin_ns

    def bag_time_ns(self, now: float) -> int:
        """The bag time reached at wall time ``now``."""
        if self.paused or self.rate == 0:
            return self._bag_ns
        return self._bag_ns + round((now - self._wall) * self.rate * 1e9)

    def due(self, log_time_ns: int) -> float:
        """Wall time a message is due at: ``-inf`` at rate 0, ``inf`` while paused."""
        if self.paused:
            return math.inf
        if self.rate == 0:
            return -math.inf
        return self._wall + (log_time_ns - self._bag_ns) / 1e9 / self.rate

    def played(self, log_time_ns: int, now: float) -> None:
        """A message was published; free-running timing is left alone (no drift)."""
        if self.paused or self.rate == 0:
            self._wall, self._bag_ns = now, max(self._bag_ns, log_time_ns)

    def set_rate(self, rate: float, now: float) -> None:
        self._wall, self._bag_ns = now, self.bag_time_ns(now)
        self.rate = rate

    def set_paused(self, paused: bool, now: float) -> None:
        self._wall, self._bag_ns = now, self.bag_time_ns(now)
        self.paused = paused


def replay_profile(profile: dict, messages: int, pacing: bool) -> dict:
    """The QoS profile (metadata form) a replayed topic is offered with.

    The recorded profile, except that with pacing on a reliable volatile
    keep-last writer gets a history of up to :data:`MAX_WINDOW` messages (at
    least its recorded depth): depth decides only what it can resend, not what
    a reader is given, and it is the acknowledgement window.
    """
    replayed = dict(profile or {})
    if (
        pacing
        and _reliable(replayed)
        and replayed.get("durability") in (None, "volatile")
        and replayed.get("history", "keep_last") == "keep_last"
    ):
        recorded = int(replayed.get("depth") or 10)
        replayed["depth"] = max(recorded, min(messages, MAX_WINDOW))
    return replayed


def ack_window(profile: dict) -> int | None:
    """Unacknowledged messages a writer of ``profile`` may have; None: no acknowledgements."""
    if not _reliable(profile or {}):
        return None
    if (profile or {}).get("history") == "keep_all":
        return MAX_WINDOW
    return max(1, int((profile or {}).get("depth") or 10))


def _reliable(profile: dict) -> bool:
    return profile.get("reliability", "reliable") in ("reliable", "system_default")


class AckWindow:
    """Counts each topic's messages published since all its readers last acknowledged all.

    ``windows`` maps topic -> window (None: best effort, never waited for).
    Warnings are produced once per topic; messages given up on are tallied in
    :attr:`unacknowledged`.
    """

    def __init__(self, windows: dict):
        self.windows = dict(windows)
        self.pending = dict.fromkeys(windows, 0)
        self.unacknowledged = dict.fromkeys(windows, 0)
        self._warned: set[str] = set()

    def full(self, topic: str) -> bool:
        """Whether one more message could overwrite one not yet acknowledged: wait first."""
        window = self.windows[topic]
        return window is not None and self.pending[topic] >= window

    def published(self, topic: str) -> None:
        if self.windows[topic] is not None:
            self.pending[topic] += 1

    def acked(self, topic: str) -> None:
        self.pending[topic] = 0

    def waiting(self) -> list:
        """Topics with messages not known to be acknowledged."""
        return [t for t, n in self.pending.items() if n]

    def stalled(self, topic: str, waited_s: float) -> str | None:
        """The one-time warning that a topic's readers are still not acknowledging."""
        return self._once(
            topic,
            f"{topic}: up to {self.pending[topic]} message(s) not "
            f"acknowledged after {waited_s:.0f} s; still waiting "
            "(a reader is slow, stuck or dead)",
        )

    def give_up(self, topic: str, timeout_ms: int) -> str | None:
        """Stop waiting for a topic; the one-time warning, or None if already given."""
        count = self.pending[topic]
        self.unacknowledged[topic] += count
        self.pending[topic] = 0
        return self._once(
            topic,
            f"{topic}: up to {count} message(s) not acknowledged within "
            f"wait_for_all_acked_ms={timeout_ms}; going on, a reader may "
            "miss them (counted in the final report)",
        )

    @property
    def total_unacknowledged(self) -> int:
        return sum(self.unacknowledged.values())

    def _once(self, topic: str, text: str) -> str | None:
        if topic in self._warned:
            return None
        self._warned.add(topic)
        return text


def progress_line(done: int, total: int, bag_time_s: float, messages_per_s: float) -> str:
    """One progress line: messages done/total, bag time reached and the rate achieved."""
    return (
        f"bag_replay: {done}/{total} messages, bag time {bag_time_s:.3f} s, "
        f"{messages_per_s:.0f} messages/s"
    )
