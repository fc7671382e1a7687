"""One viewer of the live view: its subscriptions and its bounded send queue.

What is queued for a viewer is bounded in messages and in bytes (:class:`QueueBound`), so that
memory stays bounded whatever the viewer does:

- Message Data frames: past the bound, the oldest queued frame is dropped for the newest (a viewer
  that falls behind sees the latest state, with gaps, and is told ``"Send buffer limit reached"``);
- a viewer that has taken nothing from its queue for ``stall_s`` while a whole bound's worth
  more (messages or bytes) was dropped is not reading: it is disconnected (:data:`STALLED`),
  which frees its place under the connection cap;
- JSON messages (Server Info, Advertise, Status replies) are never dropped: a viewer that lets
  more than the bound pile up is disconnected.

A queue may hold one message bigger than the byte bound (an Advertise of many schemas). The
payload of a frame is the publisher's bytes object, shared by every viewer's queue; the frame
(its 13-byte header, then the payload) is made when it is sent.
"""

import asyncio
import collections
from dataclasses import dataclass
import time

from tracker.live.view.wire import HEADER, OP_MESSAGE_DATA

QUEUED, DROPPED, STALLED = 0, 1, 2  # what push_frame did
DROP_STATUS_INTERVAL_S = 2.5  # "Send buffer limit reached" at most this often (as the Foxglove SDK)


@dataclass(frozen=True)
class QueueBound:
    """What may be queued for one viewer: ``messages`` (each queue) and ``bytes`` (both queues together);
    ``stall_s``: how long a viewer may take nothing while frames are dropped before it is disconnected."""

    messages: int = 1024
    bytes: int = 2 * 1024 * 1024
    stall_s: float = 5.0

    def __post_init__(self):
        if int(self.messages) < 1:
            raise ValueError(f"queue bound: messages must be at least 1, got {self.messages}")
        if int(self.bytes) < 1:
            raise ValueError(f"queue bound: bytes must be at least 1, got {self.bytes}")
        if not self.stall_s >= 0:
            raise ValueError(f"queue bound: stall_s must be >= 0, got {self.stall_s}")


class Viewer:
    """One connection. Every field but ``ws`` and ``wake`` is guarded by the view's lock."""

    def __init__(self, ws, bound, now=None):
        self.ws = ws
        self.subprotocol = ws.subprotocol
        self.peer = _peer(ws)
        self.bound = bound
        self.subscriptions = {}  # subscription id -> channel id
        self.by_channel = {}  # channel id -> subscription id
        self.control = collections.deque()  # JSON texts, sent first
        self.data = collections.deque()  # (channel id, subscription id, log time ns, payload)
        self.queued_bytes = 0  # of both queues (a frame counts its header)
        self.wake = asyncio.Event()  # set on the loop: something to send
        self.wake_pending = False
        self.dropped = 0
        self.unread_frames = self.unread_bytes = 0  # dropped since the sender last took a message
        self.last_taken = time.monotonic() if now is None else now  # when the sender last took one
        self.last_drop_status = -DROP_STATUS_INTERVAL_S
        self.open = True
        self.opened_s = time.monotonic() if now is None else now
        self.ever_subscribed = False  # a viewer that never subscribes may give its place to one that does

    def push_control(self, text):
        """Queue a JSON message; ``False`` (nothing queued) if that would pass the bound."""
        if self.control and (len(self.control) >= self.bound.messages
                             or self.queued_bytes + len(text) > self.bound.bytes):
            return False
        self.control.append(text)
        self.queued_bytes += len(text)
        return True

    def push_frame(self, channel_id, subscription_id, log_time_ns, payload, now):
        """Queue a Message Data frame at ``now`` (monotonic s), dropping the oldest ones past the bound.

        Returns :data:`QUEUED`, :data:`DROPPED` (frames were dropped) or :data:`STALLED` (the viewer
        took nothing for ``stall_s`` while a bound's worth was dropped: disconnect it).
        """
        size = HEADER.size + len(payload)
        dropped = QUEUED
        while self.data and (len(self.data) >= self.bound.messages
                             or self.queued_bytes + size > self.bound.bytes):
            old = self.data.popleft()
            old_size = HEADER.size + len(old[3])
            self.queued_bytes -= old_size
            self.dropped += 1
            self.unread_frames += 1
            self.unread_bytes += old_size
            dropped = DROPPED
        self.data.append((channel_id, subscription_id, log_time_ns, payload))
        self.queued_bytes += size
        if ((self.unread_frames >= self.bound.messages or self.unread_bytes >= self.bound.bytes)
                and now - self.last_taken >= self.bound.stall_s):
            return STALLED
        return dropped

    def next_message(self, now=None):
        """The next message to send (JSON text or frame bytes), taken at ``now`` (monotonic s), or ``None``;
        frames of ended subscriptions are skipped."""
        message = None
        if self.control:
            message = self.control.popleft()
            self.queued_bytes -= len(message)
        while message is None and self.data:
            channel_id, subscription_id, log_time_ns, payload = self.data.popleft()
            self.queued_bytes -= HEADER.size + len(payload)
            if self.subscriptions.get(subscription_id) == channel_id:
                message = HEADER.pack(OP_MESSAGE_DATA, subscription_id, log_time_ns) + payload
        if message is not None:
            self.unread_frames = self.unread_bytes = 0
            self.last_taken = time.monotonic() if now is None else now
        return message

    def clear(self):
        """Forget everything queued and every subscription."""
        self.control.clear()
        self.data.clear()
        self.queued_bytes = 0
        self.subscriptions.clear()
        self.by_channel.clear()


def _peer(ws):
    address = getattr(ws, "remote_address", None)
    if not address:
        return "?"
    host, port = address[0], address[1]
    return f"[{host}]:{port}" if ":" in str(host) else f"{host}:{port}"
