"""One connection of the live view, from its TCP accept to its close: what :class:`Connections` adds to
:class:`~tracker.live.view.server.LiveView`.

The opening handshake (the ``Origin`` allow-list: HTTP 403; the viewer cap: HTTP 503), the TCP
connections past the viewers and :data:`HANDSHAKE_SLOTS` (closed at once), the connection's one
reader (client messages: subscribe, unsubscribe, a Status reply to anything else; a frame that
breaks a bound closes it) and its one writer (the viewer's queue, JSON messages first).
"""

import asyncio
import http
import json
import logging

try:  # the live view is optional; the rest of tracker does not need websockets
    from websockets.asyncio.server import ServerConnection
    from websockets.exceptions import ConnectionClosed
except ImportError:  # pragma: no cover - exercised only where websockets is missing
    ServerConnection = object

    class ConnectionClosed(Exception):
        """Stands in for websockets' (never raised: LiveView.start() refuses without websockets)."""

from tracker.live.view import wire
from tracker.live.view.origins import shown
from tracker.live.view.viewer import Viewer

HANDSHAKE_SLOTS = 16  # TCP connections, beyond the viewers, that may be in their opening handshake
IDLE_VIEWER_S = 10.0  # a viewer that has subscribed to nothing for this long gives its place to a new one
CLOSE_GRACE_S = 1.0  # a connection being closed that has not taken its close frame by then is aborted
CLOSE_POLICY, CLOSE_TRY_AGAIN = 1008, 1013  # RFC 6455 section 7.4.1; IANA WebSocket close codes

log = logging.getLogger("tracker.live.view.server")


class Connections:
    """The connection handling of :class:`~tracker.live.view.server.LiveView` (its lock, viewers, channels,
    counters and notices are the view's)."""

    def _start_close(self, client, kind, code, reason):
        """On the loop: tell the operator, and close the connection (aborted if it does not take the close)."""
        self._notices(kind, client.peer.rpartition(":")[0], f"live view: viewer {client.peer} disconnected: {reason}")
        task = asyncio.ensure_future(close_connection(client.ws, code, reason))
        self._closing.add(task)
        task.add_done_callback(self._closing.discard)

    def _process_request(self, connection, request):
        """The opening handshake: HTTP 403 for an origin not allowed, 503 when the viewers are at the cap."""
        origins = request.headers.get_all("Origin")
        origin = origins[0] if len(origins) == 1 else None
        peer = connection.remote_address[0] if connection.remote_address else "?"
        if len(origins) > 1 or not self.origins.allows(origin):
            with self._lock:
                self._refused["origin"] += 1
            shown_origin = shown(origin) if len(origins) == 1 else f"{len(origins)} Origin headers"
            self._notices("origin", origin, f"live view: refused a connection from {peer}: Origin {shown_origin} "
                                            "is not allowed (--foxglove-origin ORIGIN allows one)")
            return connection.respond(http.HTTPStatus.FORBIDDEN, f"Origin {shown_origin} is not allowed; "
                                                                 f"allowed: {self.origins.describe()}\n")
        with self._lock:
            count = len(self._clients)
            idle = None
            if count >= self.max_viewers:
                idle = self._idle_viewer()
                if idle is None:
                    self._refused["full"] += 1
                else:  # its place goes to the new viewer now; the close follows on the loop
                    self._disconnect(idle, "idle", CLOSE_TRY_AGAIN, f"live view full: subscribed to nothing for "
                                                                    f"{IDLE_VIEWER_S:g} s, its place given to a new "
                                                                    "viewer")
                    count -= 1
        if count >= self.max_viewers:
            self._notices("full", peer, f"live view: refused a viewer from {peer}: {count} viewers connected, "
                                        "the most it serves")
            return connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE,
                                      f"live view full: {count} viewers connected, at most {self.max_viewers}\n")
        return None

    def _idle_viewer(self):
        """Lock held: the oldest viewer that has never subscribed, connected at least :data:`IDLE_VIEWER_S`."""
        import time

        now = time.monotonic()
        idle = [c for c in self._clients if not c.ever_subscribed and now - c.opened_s >= IDLE_VIEWER_S]
        return min(idle, key=lambda c: c.opened_s, default=None)

    def _refuse_connection(self, connection):
        """On the loop: a TCP connection past the viewers and the handshake slots is closed at once."""
        with self._lock:
            self._refused["handshakes"] += 1
        peer = connection.remote_address[0] if connection.remote_address else "?"
        self._notices("handshakes", peer, f"live view: closed a connection from {peer}: {len(self._connections) - 1} "
                                          "connections already open")
        connection.transport.abort()

    async def _handle(self, ws):
        client = Viewer(ws, self.bound)
        with self._lock:
            if self._closed:
                return
            full = len(self._clients) >= self.max_viewers
            if full:  # two handshakes raced past _process_request
                self._refused["full"] += 1
            else:
                self._clients.add(client)
                channels = [c.advertisement for c in self._channels.values()]
                self._push_control(client, self._server_info())
                self._push_control(client, json.dumps({"op": "advertise", "channels": channels}))
        if full:
            await close_connection(ws, CLOSE_TRY_AGAIN, f"live view full: at most {self.max_viewers} viewers",
                                   read=True)
            return
        log.info("live view: viewer %s connected (%s)", client.peer, client.subprotocol)
        sender = asyncio.create_task(self._send_loop(client))
        try:
            async for message in ws:
                self._on_message(client, message)
        except wire.ClientViolation as violation:
            with self._lock:
                if client.open:
                    self._forget(client)
                    self._disconnected["violation"] += 1
            self._notices("violation", client.peer.rpartition(":")[0],
                          f"live view: viewer {client.peer} disconnected: {violation.reason}")
            await close_connection(ws, violation.code, violation.reason, read=True)
        except ConnectionClosed:
            pass
        finally:
            with self._lock:
                self._forget(client)
            sender.cancel()
            await asyncio.gather(sender, return_exceptions=True)
            log.info("live view: viewer %s disconnected (%d frames dropped)", client.peer, client.dropped)

    async def _send_loop(self, client):
        """The one writer of a connection: its JSON messages first, then its Message Data frames."""
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                with self._lock:
                    client.wake_pending = False
                while True:
                    with self._lock:
                        message = client.next_message()  # a viewer forgotten has nothing queued
                    if message is None:
                        break
                    await client.ws.send(message)
        except ConnectionClosed:
            pass

    def _reply(self, client, level, message):
        with self._lock:
            self._push_control(client, wire.status(level, message))

    def _on_message(self, client, message):
        """Handle one client message; a frame that ends the connection raises :class:`wire.ClientViolation`."""
        if isinstance(message, bytes):
            if not message:
                return  # ignored, as the SDK does
            capability = wire.UNSUPPORTED_BINARY.get(message[0])
            self._reply(client, wire.STATUS_ERROR, f"Server does not support {capability} capability" if capability
                        else f"Invalid message: unknown binary opcode {message[0]:#04x}")
            return
        msg = wire.decode(message)
        if isinstance(msg, str):
            self._reply(client, wire.STATUS_ERROR, msg)
        elif msg["op"] == "subscribe":
            self._subscribe(client, msg)
        elif msg["op"] == "unsubscribe":
            self._unsubscribe(client, msg)
        elif msg["op"] in wire.UNSUPPORTED_OPS:
            self._reply(client, wire.STATUS_ERROR, f"Server does not support {wire.UNSUPPORTED_OPS[msg['op']]} "
                                                   "capability")
        else:
            self._reply(client, wire.STATUS_ERROR, f"Invalid message: unknown op {msg['op']!r}")

    def _subscribe(self, client, msg):
        pairs = wire.subscriptions(msg)
        if pairs is None:
            self._reply(client, wire.STATUS_ERROR, "Invalid message: subscribe needs 'subscriptions', "
                                                   "a list of {id: uint32, channelId}")
            return
        replies = []
        with self._lock:
            for subscription_id, channel_id in pairs:
                channel = self._channels.get(channel_id)
                if channel is None:
                    replies.append((wire.STATUS_ERROR, f"Unknown channel ID: {channel_id}"))
                elif channel_id in client.by_channel:
                    replies.append((wire.STATUS_WARNING, f"Client is already subscribed to channel: {channel_id}; "
                                                         "ignoring subscription"))
                elif subscription_id in client.subscriptions:
                    replies.append((wire.STATUS_ERROR, f"Subscription ID was already used: {subscription_id}; "
                                                       "ignoring subscription"))
                elif client.open:
                    client.ever_subscribed = True
                    client.subscriptions[subscription_id] = channel_id
                    client.by_channel[channel_id] = subscription_id
                    channel.subscribers[client] = subscription_id
            for level, text in replies:
                self._push_control(client, wire.status(level, text))

    def _unsubscribe(self, client, msg):
        ids = wire.subscription_ids(msg)
        if ids is None:
            self._reply(client, wire.STATUS_ERROR,
                        "Invalid message: unsubscribe needs 'subscriptionIds', a list of uint32")
            return
        with self._lock:
            for subscription_id in ids:  # unknown ids are ignored, as the SDK does
                channel_id = client.subscriptions.pop(subscription_id, None)
                if channel_id is None:
                    continue
                client.by_channel.pop(channel_id, None)
                channel = self._channels.get(channel_id)
                if channel is not None:
                    channel.subscribers.pop(client, None)


async def close_connection(ws, code, reason, read=False):
    """Close ``ws`` with ``code`` and ``reason``; abort it if it has not taken the close within the grace.

    ``read``: also read (and drop) what the client still sends, which nobody else reads: its close
    frame comes after those messages, and websockets stops reading once 4 are queued unread.
    """
    abort = asyncio.get_running_loop().call_later(CLOSE_GRACE_S, ws.transport.abort)
    reader = asyncio.ensure_future(_read_to_the_end(ws)) if read else None
    try:
        await ws.close(code, reason)
    finally:
        abort.cancel()
        if reader is not None:
            reader.cancel()
            await asyncio.gather(reader, return_exceptions=True)


async def _read_to_the_end(ws):
    try:
        async for _ in ws:
            pass
    except ConnectionClosed:
        pass


def counted_connection(view):
    """The connection class of ``view``'s server: counts TCP connections, closes those past the cap at once."""

    class CountedConnection(ServerConnection):
        def connection_made(self, transport):
            super().connection_made(transport)
            view._connections.add(self)
            if len(view._connections) > view.max_viewers + HANDSHAKE_SLOTS:
                view._refuse_connection(self)

        def connection_lost(self, exc):
            view._connections.discard(self)
            super().connection_lost(exc)

    return CountedConnection
