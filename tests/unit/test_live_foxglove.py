"""The live view's server (the Foxglove SDK on 127.0.0.1, no ROS) as clients meet it: a viewer that
decodes every stream, a client that never reads, a client sending garbage; and the shipped layout."""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import foxglove_client as fc
import numpy as np
import pytest

from sar_agent.live_foxglove import FoxgloveSink, ThrottledWarnings, route_sdk_log
from sar_agent.live_scene import SceneState
from sar_agent.live_view import EPISODE, STREAMS, CameraFrame, LiveViewConfig, topic

REPO = Path(__file__).resolve().parents[2]
BIG = np.zeros((480, 640, 3), np.uint8).tobytes()  # the e-puck2's camera, rgb8


@pytest.fixture
def sink() -> Any:
    server = FoxgloveSink(LiveViewConfig(port=0), ["/robot0", "/robot1"])  # port 0: any free port
    yield server
    server.close()


def log_everything(sink: FoxgloveSink, robot: int, frame: bytes = b"\x00" * 6084, width: int = 52,
                   height: int = 39) -> None:
    sink.camera(robot, CameraFrame(1, "camera", frame, "rgb8", width, height, width * 3))
    sink.network_input(robot, np.zeros((39, 52, 3), np.uint8), 1)
    sink.step(robot, {"action": 1, "q_values": [0.0] * 5}, 1)
    sink.scene(robot, SceneState().scene(), 1)
    sink.episode(robot, {"episode": 3, "return": 1.5}, 1)


async def wait_until(condition: Any, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.02)


def test_a_viewer_sees_five_channels_per_robot_and_decodes_each(sink: FoxgloveSink) -> None:
    async def viewer() -> dict[str, Any]:
        async with await fc.connect(sink.port) as ws:
            assert ws.subprotocol == "foxglove.sdk.v1"
            info, channels = await fc.advertised_channels(ws, 10, 5.0)
            assert info["capabilities"] == []  # nothing but reading: no publishing, services or parameters
            assert {c.topic for c in channels.values()} == {topic(r, s) for r in (0, 1) for s in STREAMS}
            assert {c.metadata["robot"] for c in channels.values()} == {"/robot0", "/robot1"}
            subscriptions = await fc.subscribe(ws, channels)
            await wait_until(lambda: all(sink.wants(1, stream) for stream in STREAMS))
            log_everything(sink, 1)
            decoded: dict[str, Any] = {}
            while len(decoded) < 5:
                data = fc.message_data(await asyncio.wait_for(ws.recv(), 5.0))
                if data:
                    channel = subscriptions[data[0]]
                    decoded[channel.topic] = channel.decode(data[2])
            return decoded

    decoded = asyncio.run(viewer())
    assert decoded[topic(1, "camera")]["width"] == 52 and decoded[topic(1, "input")]["encoding"] == "rgb8"
    assert decoded[topic(1, "step")]["action"] == 1 and decoded[topic(1, EPISODE)]["return"] == 1.5
    assert {e["id"] for e in decoded[topic(1, "scene")]["entities"]} == {"arena", "robot", "path", "last_path"}


def test_a_client_that_never_reads_does_not_hold_up_logging_nor_the_next_viewer(sink: FoxgloveSink) -> None:
    async def scenario() -> tuple[float, int]:
        stalled = await fc.connect(sink.port, max_queue=1)  # stops reading at once: TCP backs up
        _, channels = await fc.advertised_channels(stalled, 10, 5.0)
        # The camera only: subscribed to the episode channel too, it would make wants(0, EPISODE) true
        # before the viewer's own subscription is in, and the episode could be logged before it is.
        await fc.subscribe(stalled, {c.id: c for c in channels.values() if c.topic == topic(0, "camera")})
        await wait_until(lambda: sink.wants(0, "camera"))
        started = time.perf_counter()
        for _ in range(400):  # 370 MB of frames into one client that reads none of them
            sink.camera(0, CameraFrame(1, "camera", BIG, "rgb8", 640, 480, 1920))
            await asyncio.sleep(0)
        elapsed = time.perf_counter() - started
        async with await fc.connect(sink.port) as viewer:
            _, channels = await fc.advertised_channels(viewer, 10, 5.0)
            subscriptions = await fc.subscribe(viewer, {c.id: c for c in channels.values()
                                                        if c.topic == topic(0, EPISODE)})
            await wait_until(lambda: sink.wants(0, EPISODE))
            sink.episode(0, {"episode": 7}, 1)
            data = fc.message_data(await asyncio.wait_for(viewer.recv(), 5.0))
            episode = subscriptions[data[0]].decode(data[2])["episode"]
        stalled.transport.abort()  # gone without a goodbye, mid-stream
        return elapsed, episode

    elapsed, episode = asyncio.run(scenario())
    assert elapsed < 10.0, f"{elapsed:.1f} s for 400 frames"  # ~0.5 ms each: the copy into the SDK, no waiting
    assert episode == 7


def test_garbage_from_a_client_is_refused_and_logged_throttled(sink: FoxgloveSink) -> None:
    warnings: list[str] = []
    route_sdk_log(warnings.append)

    async def garbage() -> list[dict[str, Any]]:
        async with await fc.connect(sink.port) as ws:
            _, channels = await fc.advertised_channels(ws, 10, 5.0)
            for junk in ("not json", b"\x07\x00junk", json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": 1, "channelId": 9999}]}), json.dumps({"op": "advertise", "channels": [
                    {"id": 1, "topic": "/cmd_vel", "encoding": "json", "schemaName": "x"}]})):
                await ws.send(junk)
            replies = []
            for _ in range(4):
                try:
                    replies.append(json.loads(await asyncio.wait_for(ws.recv(), 2.0)))
                except TimeoutError:
                    break
            return replies

    replies = asyncio.run(garbage())
    assert replies and all(reply["op"] == "status" and reply["level"] == 2 for reply in replies)
    assert any("clientPublish" in reply["message"] for reply in replies)  # a client cannot publish
    assert 1 <= len(warnings) <= 2 and all(line.startswith("live view: ") for line in warnings)


def test_throttled_warnings_pass_one_line_per_window_and_count_the_rest() -> None:
    import logging

    now, lines = [0.0], []
    handler = ThrottledWarnings(lines.append, every=10.0, clock=lambda: now[0])
    record = logging.LogRecord("foxglove", logging.ERROR, __file__, 1, "bad message", None, None)
    for step in range(30):
        now[0] = step
        handler.emit(record)
    assert lines == ["live view: bad message", "live view: bad message (9 more since the last)",
                     "live view: bad message (9 more since the last)"]


def test_a_port_in_use_is_a_clear_error_the_user_cures() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ValueError, match=f"cannot listen on 127.0.0.1:{port}.*live_view_port"):
            FoxgloveSink(LiveViewConfig(port=port), ["/"])


def test_the_shipped_layout_is_current_and_names_the_live_view_s_topics() -> None:
    done = subprocess.run([sys.executable, str(REPO / "launch_scripts" / "live_view_layout.py"), "--check"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    layout = json.loads((REPO / "docs" / "foxglove_layout.json").read_text())
    panels = layout["configById"]

    def leaves(node: Any) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    tabs = panels[layout["layout"]]["tabs"]
    shown = [panel for tab in tabs for panel in leaves(tab["layout"])]
    assert sorted(shown + [layout["layout"]]) == sorted(panels)  # every panel placed once, none missing
    text = json.dumps(panels)
    for stream in STREAMS:
        assert topic(0, stream) in text, stream
