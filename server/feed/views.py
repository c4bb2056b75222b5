"""What the websocket clients see: the live state, or a replay stage beside it.

Every client sees the same view. In the live view the live broadcast sends everything. When a
replay stage is shown (`show(stage_broadcast)`), the live broadcast is muted but for the
server's own facts (nodes, alerts: `server.feed.broadcast.SERVER_FACTS`), the stage's broadcast
sends the recording's state, and every client starts over with the stage's snapshot (which
begins with `hello`, so the dashboard drops what it showed before). The live state itself is
never written by a replay.

Frames that belong to neither state (the recorder's `recording`, the replay's `replay`) are
`publish_fact`ed here: sent to every client at once and put in every new client's snapshot,
whatever the view.
"""

from __future__ import annotations

from collections.abc import Callable

from server.feed.broadcast import Broadcast, Keyed
from server.feed.hub import Hub
from server.feed.outbox import Outbox


class Views:
    """The view shown to every websocket client.

    Args:
        hub: The connected clients.
        live: The live state's broadcast.
    """

    def __init__(self, hub: Hub, live: Broadcast) -> None:
        self.hub, self.live = hub, live
        self.shown = live
        self._facts: dict[str, str] = {}

    @property
    def replaying(self) -> bool:
        return self.shown is not self.live

    def connect(self, notify: Callable[[], None] | None = None) -> Outbox:
        """A new client's outbox, primed with the shown view's snapshot."""
        while True:
            shown = self.shown
            with shown.state.lock, self.hub.state.lock:
                if shown is self.shown:  # else a `show` came between: prime with the new view
                    return self.hub.connect(self._snapshot, notify)

    def show(self, broadcast: Broadcast | None) -> None:
        """Show a replay stage's broadcast (None: the live state again); clients start over.

        The stage's broadcast is started here (it listens to its state from now on); the one
        shown before, if a stage's, is stopped.
        """
        target = broadcast or self.live
        previous = self.shown
        if previous is not self.live and previous is not target:
            previous.stop()
        with target.state.lock, self.hub.state.lock:
            if target is not self.live and target is not previous:
                target.start()
            self.live.muted = target is not self.live
            self.shown = target
            self.hub.show(target.state)
            self.hub.reprime(self._snapshot)

    def publish_fact(self, key: str, frame: str) -> None:
        """Send `frame` to every client (latest wins under `key`) and to every new one."""
        with self.hub.state.lock:
            self._facts[key] = frame
            self.hub.broadcast(frame, key)

    def _snapshot(self) -> list[Keyed]:
        frames = list(self.shown.snapshot())
        if self.shown is not self.live:
            frames += self.live.server_fact_frames()
        frames += [(frame, key) for key, frame in self._facts.items()]
        return frames
