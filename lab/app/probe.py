"""A browser tab without a browser: a websocket client that viser treats as a real tab.

viser registers a client when its first camera message arrives; from then on the server
builds the tab's session and GUI and streams it scene and GUI messages, exactly as for
Chromium. The probe drains those messages (so the server's send path is exercised) and
can send GUI events (a slider moved) the way the browser does. Used by the server tests
and by benchmarks/bench_sessions.py.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Self

import msgspec
import viser
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect


class ProbeClient:
    """One fake tab connected to a viser server at `url` (http://host:port)."""

    def __init__(self, url: str, width: int = 1280, height: int = 800) -> None:
        ws_url = url.replace("http://", "ws://").replace("https://", "wss://")
        self._ws = connect(
            ws_url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None, open_timeout=10, compression=None
        )
        self.received_bytes = 0
        self.received_messages = 0
        self._lock = threading.Lock()
        self._closed = False
        self._thread = threading.Thread(target=self._drain, name="probe-drain", daemon=True)
        self._thread.start()
        self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": [1.0, 0.0, 0.0, 0.0],
                "position": [0.5, -1.5, 0.5],
                "fov": 1.0,
                "near": 0.01,
                "far": 100.0,
                "image_height": height,
                "image_width": width,
                "look_at": [0.0, 0.0, 0.0],
                "up_direction": [0.0, 0.0, 1.0],
            }
        )

    def send(self, message: dict[str, Any]) -> None:
        with self._lock:
            self._ws.send(msgspec.msgpack.encode(message))

    def set_value(self, uuid: str, value: Any) -> float:
        """Send a GUI input's new value as the browser does; returns the send time (perf_counter)."""
        t = time.perf_counter()
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})
        return t

    def _drain(self) -> None:
        try:
            while True:
                raw = self._ws.recv()
                self.received_messages += 1
                self.received_bytes += len(raw)
        except (ConnectionClosed, OSError, RuntimeError):
            pass

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._ws.close()
        finally:
            self._thread.join(timeout=5)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
