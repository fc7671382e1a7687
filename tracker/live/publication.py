"""A live run published on the Foxglove live view as it happens: :class:`LivePublication`.

The plan's channels are played on the run's timeline (each message when this computer's clock
reaches its log time); the controller's are published by :class:`~tracker.live.session.Recorder`
as its callbacks come.
"""

import threading
import time

from tracker.live.session import CONTROLLER_TOPICS, NS_PER_S, SCHEMAS


class LivePublication:
    """Publishes a run on a :class:`~tracker.live.view.LiveView` as it happens.

    ``channels`` are ``(topic, schema_name, schema)`` of the plan channels; ``messages`` an iterator
    of ``(run_ns, topic, payload)`` in time order (made lazily, on the player's thread), published
    when this computer's clock reaches each time (at once for times already past). The controller
    channels are advertised too and published by :class:`~tracker.live.session.Recorder` as STATUS
    replies arrive.
    """

    def __init__(self, view, channels, messages, clock_ns=time.time_ns):
        self.view = view
        self.ids = {}
        for topic, schema_name, schema in channels:
            self.ids[topic] = view.add_channel(topic, schema_name, schema)
        for topic in CONTROLLER_TOPICS:
            if topic not in self.ids:
                self.ids[topic] = view.add_channel(topic, *SCHEMAS[topic])
        self.messages = messages
        self.clock_ns = clock_ns
        self.published = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name="tracker-live-player", daemon=True)

    def start(self):
        self._thread.start()
        return self

    def close(self):
        """Stop the player (what was not yet due is not published)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)

    def wants(self, topic):
        """Whether any client is subscribed to ``topic`` (to skip encoding what nobody reads)."""
        return topic in self.ids and self.view.has_subscribers(self.ids[topic])

    def publish(self, topic, time_ns, payload):
        self.view.publish(self.ids[topic], int(time_ns), payload)
        self.published += 1

    def _play(self):
        for time_ns, topic, payload in self.messages:
            while True:
                wait_s = (time_ns - self.clock_ns()) / NS_PER_S
                if wait_s <= 0 or self._stop.wait(min(wait_s, 0.5)):
                    break
            if self._stop.is_set():
                return
            if topic in self.ids:
                self.publish(topic, time_ns, payload)
