"""``SimulatorClient``: how an episode's world is set up, by the simulator or by hand.

service: sim_node's seed, arena_index (and layout, randomization, shift) parameters, then its reset
service. manual: a real robot; someone puts it in place and calls the agent's ~/episode_ready. The
service clients and ~/episode_ready need the node to be spun by someone else, in a background thread.
"""

from __future__ import annotations

import re
import threading
import time
from collections import Counter
from typing import Any

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from std_srvs.srv import Trigger

from sar_agent.envs import ARENA_SETTINGS, SimulatorLost
from sar_agent.ros.config import MANUAL_RESET_MODE, SERVICE_RESET_MODE, RosEnvConfig
from sar_agent.ros.shutdown import ensure_running
from sar_msgs_py import names

SERVICE_RETRY_SEC = 2.0  # wall s without an answer before a service request is sent again
NO_SETTINGS = ("", "", "")  # the simulator's layout, randomization and shift when it starts (its defaults)


class SimulatorClient:
    def __init__(self, node: Node, config: RosEnvConfig, counters: Counter[str]) -> None:
        self.node, self.config, self.counters = node, config, counters
        self._reset_client = node.create_client(Trigger, names.SERVICE_RESET)
        self._parameter_client = node.create_client(SetParameters, f"{config.sim_node}/set_parameters")
        self._settings_sent = NO_SETTINGS  # the simulator's layout, randomization and shift as last set
        self._episode_ready = threading.Event()
        self._waiting_for_ready = False
        if config.reset_mode == MANUAL_RESET_MODE:  # served by the node's background executor
            self._ready_service = node.create_service(Trigger, names.SERVICE_EPISODE_READY, self._on_episode_ready)

    def answers(self) -> bool:
        """Whether the reset service is on the graph (always, for a manual reset): a quick look."""
        return self.config.reset_mode != SERVICE_RESET_MODE or self._reset_client.service_is_ready()

    def forget_settings(self) -> None:
        self._settings_sent = NO_SETTINGS  # a new simulator starts with its defaults

    def reset(self, arena: tuple[int, int], settings: tuple[str, str, str]) -> int:
        """Builds the chosen arena in sim_node; returns the stamp of its first observation."""
        self._select_arena(*arena, settings)
        response = self._call(self._reset_client, Trigger.Request(), "reset")
        if not response.success:
            raise RuntimeError(f"simulator reset failed: {response.message}")
        match = re.search(r"stamp_ns=(\d+)", response.message)
        return int(match.group(1)) if match else 0

    def wait_for_episode_ready(self) -> None:
        """Until someone calls ~/episode_ready, reminding them every 30 s (the robot stands stopped)."""
        self._episode_ready.clear()
        self._waiting_for_ready = True
        service = self.node.resolve_service_name(names.SERVICE_EPISODE_READY, only_expand=True)
        logger, reminder_at = self.node.get_logger(), 0.0
        try:
            while not self._episode_ready.wait(0.1):
                ensure_running(self.node.context)
                if time.monotonic() >= reminder_at:
                    logger.info(f"reset: put the robot in place, then call {service} (std_srvs/srv/Trigger)")
                    reminder_at = time.monotonic() + 30.0
        finally:
            self._waiting_for_ready = False

    def _on_episode_ready(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self._waiting_for_ready
        response.message = "episode starts" if response.success else "not waiting for a reset: ignored"
        if response.success:
            self._episode_ready.set()
        return response

    def _select_arena(self, arena_seed: int, arena_index: int, settings: tuple[str, str, str]) -> None:
        """The simulator's seed and arena_index, and its layout, randomization and shift when they
        change (a simulator that only builds the paper's arenas need not know those three)."""
        parameters = [_integer("seed", arena_seed), _integer("arena_index", arena_index)]
        parameters += [_string(name, value) for name, value, sent in zip(ARENA_SETTINGS, settings,
                                                                          self._settings_sent) if value != sent]
        response = self._call(self._parameter_client, SetParameters.Request(parameters=parameters),
                              "choosing the arena")
        failures = [r.reason for r in response.results if not r.successful]
        if failures:
            raise RuntimeError(f"simulator refused the arena parameters: {failures}")
        self._settings_sent = settings

    def _call(self, client: Any, request: Any, what: str) -> Any:
        """One service call, sent again every ``SERVICE_RETRY_SEC`` without an answer.

        Why: the server may see our request before it has matched our response reader (discovery
        matches each endpoint on its own, and slowly on a busy machine); its answer is then lost
        for good. Both calls the env makes (the arena's parameters, reset) may run twice: the
        second reset rebuilds the same arena from scratch.
        """
        if not client.wait_for_service(timeout_sec=self.config.service_timeout):
            ensure_running(self.node.context)
            raise SimulatorLost(f"{what}: service {client.srv_name} not available after "
                                f"{self.config.service_timeout} s (is sim_node running?)")
        done = threading.Event()  # set by whichever request is answered first
        deadline = time.monotonic() + self.config.service_timeout
        sent: list[Any] = []
        while True:
            sent.append(client.call_async(request))
            sent[-1].add_done_callback(lambda _f: done.set())
            resend_at = min(deadline, time.monotonic() + SERVICE_RETRY_SEC)
            while not done.wait(min(0.1, max(0.0, resend_at - time.monotonic()))):
                ensure_running(self.node.context)
                if time.monotonic() >= deadline:
                    raise SimulatorLost(f"{what}: no answer from {client.srv_name} in "
                                        f"{self.config.service_timeout} s")
                if time.monotonic() >= resend_at:
                    break
            if done.is_set():
                return next(f for f in sent if f.done()).result()
            self.counters["service_retries"] += 1
            self.node.get_logger().warn(f"{what}: no answer from {client.srv_name} in {SERVICE_RETRY_SEC} s, "
                                        "asking again", throttle_duration_sec=5.0)


def _integer(name: str, value: int) -> ParameterMsg:
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value))


def _string(name: str, value: str) -> ParameterMsg:
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))
