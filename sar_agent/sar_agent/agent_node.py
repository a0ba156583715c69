"""``agent_node``: the DQN agent as a ROS 2 node, training online over the e-puck topics.

Thin adapter: parameters -> config dataclasses, a ``RosEnv`` on this node, the pure ``Runner`` in
the main thread, and the node spun by an executor in a background thread. Exits 0 once its
episodes are done, 1 on failure, 130 when interrupted (the last checkpoint stays valid).
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sar_agent.bag import RecordPolicy
from sar_agent.dqn import PRESETS, make_config
from sar_agent.recording import EpisodeRecorder
from sar_agent.ros_env import RosEnv, RosEnvConfig, publish
from sar_agent.task import TaskConfig
from sar_agent.trainer import EpisodeRecord, Runner, RunConfig, StepRecord, per_part, summarize
from sar_msgs_py import names, qos
from sar_msgs_py.conversions import seconds_to_time
from sar_msgs_py.interrupts import InterruptOnce


def _int(low: int, high: int) -> dict[str, Any]:
    return {"integer_range": [IntegerRange(from_value=low, to_value=high, step=1)]}


def _float(low: float, high: float) -> dict[str, Any]:
    return {"floating_point_range": [FloatingPointRange(from_value=low, to_value=high, step=0.0)]}


# Learner fields a ROS parameter may override: (name, unset, description, range). The unset default
# lies outside the field's valid values and keeps the preset's; any other value goes to DQNConfig,
# which refuses what it cannot take (learning_rate 0, gamma -0.5) with a clear error.
LEARNER_OVERRIDES: tuple[tuple[str, int | float, str, dict[str, Any]], ...] = (
    ("learning_starts", -1, "env steps before learning; -1 = preset", _int(-1, 10_000_000)),
    ("gamma", -1.0, "discount factor; -1 = preset", _float(-1.0, 1.0)),
    ("learning_rate", -1.0, "Adam step size; -1 = preset", _float(-1.0, 1.0)),
    ("train_frequency", 0, "env steps per gradient step; 0 = preset", _int(0, 1000)),
    ("validation_episodes", -1, "greedy validation episodes after each part (model selection, best.pt); "
     "-1 = preset", _int(-1, 100_000)),
)


def _status(name: str, keys: tuple[str, ...], values: dict[str, Any], stamp_ns: int) -> DiagnosticArray:
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=name)
    status.values = [KeyValue(key=k, value=str(values[k])) for k in keys]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = seconds_to_time(stamp_ns / 1e9)
    return msg


class AgentNode(Node):
    def __init__(self) -> None:
        super().__init__(names.AGENT_NODE_NAME)
        self.run_config, self.env_config, self.overrides = self._declare_parameters()
        self._step_pub = self.create_publisher(DiagnosticArray, names.TOPIC_AGENT_STEP, qos.AGENT_STATE_QOS)
        self._episode_pub = self.create_publisher(DiagnosticArray, names.TOPIC_AGENT_EPISODE,
                                                  qos.AGENT_STATE_QOS)
        self.recorder = EpisodeRecorder(self.bag_folder, self.record_policy, self.resolve_topic_name)
        self.env = RosEnv(self, self.env_config, TaskConfig(reach_distance=self.reach_distance),
                          tap=self.recorder.record)

    def _declare(self, name: str, default: Any, description: str, **descriptor: Any) -> Any:
        """A read-only parameter; ``descriptor`` adds ranges or dynamic typing."""
        return self.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                         read_only=True, **descriptor)).value

    def _declare_parameters(self) -> tuple[RunConfig, RosEnvConfig, dict[str, Any]]:
        d = RunConfig()
        mode = self._declare("mode", d.mode, "train | eval | random")
        preset = self._declare("preset", "paper", f"learner preset: {' | '.join(PRESETS)}")
        episodes = self._declare("episodes", d.episodes, "training episodes", **_int(0, 100_000))
        per_part_ = self._declare("episodes_per_part", d.episodes_per_part, "epsilon restarts every part",
                                  **_int(1, 100_000))
        eval_episodes = self._declare("eval_episodes", d.eval_episodes, "evaluation episodes", **_int(0, 100_000))
        max_steps = self._declare("max_steps", 0, "step limit; 0 = 1000 in train, 400 in eval/random",
                                  **_int(0, 1_000_000))
        checkpoint = self._declare("checkpoint", "", "checkpoint to evaluate (default: output_dir's)")
        output_dir = self._declare("output_dir", "runs/default", "run folder: checkpoint, logs, bags")
        seed = self._declare("seed", d.seed, "run seed: training arenas and learner", **_int(0, 2**31 - 1))
        eval_seed = self._declare("eval_seed", d.eval_seed, "evaluation arenas; -1 = seed + 1000000",
                                  **_int(-1, 2**31 - 1))
        eval_epsilon = self._declare("eval_epsilon", d.eval_epsilon, "exploration in evaluation",
                                     **_float(0.0, 1.0))
        self.reach_distance = float(self._declare("reach_distance", TaskConfig().reach_distance,
                                                  "m, success radius", **_float(0.05, 1.0)))
        learner_overrides = {name: value for name, unset, description, value_range in LEARNER_OVERRIDES
                             if (value := self._declare(name, unset, description, **value_range)) != unset}
        # Dynamically typed: `-p record:=off` arrives as YAML boolean false.
        record = self._declare("record", "light", "all | light (frames every frames_every-th training "
                               "episode and all evaluation) | eval_only | off", dynamic_typing=True)
        record = "off" if record is False else str(record)
        frames_every = self._declare("frames_every", 25, "camera frames on every Nth training episode",
                                     **_int(1, 1_000_000))
        bag_dir = self._declare("bag_dir", "", "bag folder; '' = bags/<run name>/<train|eval_N|random_N>")
        self.record_policy = RecordPolicy(mode=str(record), frames_every=int(frames_every))
        e = RosEnvConfig()
        control_mode = self._declare("control_mode", e.mode, "lockstep | realtime (must match sim_node)")
        control_period = self._declare("control_period", e.control_period, "s per action in realtime mode",
                                       **_float(0.01, 10.0))
        command_topic = self._declare("command_topic", e.command_topic, "cmd_vel | wheel_velocities")
        reset_mode = self._declare("reset_mode", e.reset_mode, "service (sim_node builds each arena) | manual "
                                   "(a real robot: reset waits for a call of ~/episode_ready)")
        timeout = self._declare("observation_timeout", e.observation_timeout, "s before a step is given up",
                                **_float(0.01, 600.0))
        poll = self._declare("observation_poll_period", e.observation_poll_period,
                             "s a step polls for its observation before it blocks (0 = block)", **_float(0.0, 1.0))
        width = self._declare("image_width", e.image_width, "px, must match the camera", **_int(8, 1280))
        height = self._declare("image_height", e.image_height, "px, must match the camera", **_int(6, 960))
        run = RunConfig(mode=str(mode), episodes=int(episodes), episodes_per_part=int(per_part_),
                        eval_episodes=int(eval_episodes), max_steps=int(max_steps), seed=int(seed),
                        eval_seed=int(eval_seed), eval_epsilon=float(eval_epsilon), output_dir=Path(output_dir),
                        checkpoint=Path(checkpoint) if checkpoint else None)
        env = RosEnvConfig(image_width=int(width), image_height=int(height), mode=str(control_mode),
                           control_period=float(control_period), command_topic=str(command_topic),
                           observation_timeout=float(timeout), observation_poll_period=float(poll),
                           reset_mode=str(reset_mode))
        overrides: dict[str, Any] = {"preset": str(preset), "seed": int(seed),
                                     "image_shape": (int(height), int(width), 3),
                                     "episodes_per_part": int(per_part_),
                                     # The paper decays epsilon over the first half of each part.
                                     "epsilon_decay_episodes": int(per_part_) // 2,
                                     **learner_overrides}
        self.bag_folder = Path(bag_dir) if bag_dir else Path("bags") / run.output_dir.name / run.run_stem
        return run, env, overrides

    # --- hooks: live state for plots and recorders -------------------------------------------
    def on_episode_start(self, mode: str, episode: int) -> None:
        self.recorder.begin_episode(mode, episode)

    def on_step(self, record: StepRecord) -> None:
        values = {"mode": record.mode, "episode": record.episode, "step": record.step, "action": record.action,
                  "reward": f"{record.reward:.6f}", "epsilon": f"{record.epsilon:.4f}",
                  "q_values": ",".join(f"{q:.5f}" for q in record.q_values),
                  "distance": f"{record.distance:.5f}"}
        msg = _status(names.STEP_STATUS_NAME, names.STEP_KEYS, values, record.stamp_ns)
        publish(self._step_pub, msg, self.context)  # the context may be shut down from outside
        self.recorder.record(names.TOPIC_AGENT_STEP, msg, record.stamp_ns)

    def on_episode_end(self, record: EpisodeRecord) -> None:
        values = {"mode": record.mode, "part": record.part, "episode": record.episode, "steps": record.steps,
                  "success": int(record.success), "return": f"{record.episode_return:.6f}",
                  "epsilon": f"{record.epsilon:.4f}", "loss": f"{record.loss:.6f}",
                  "arena_seed": record.arena_seed, "arena_index": record.arena_index,
                  "steps_per_second": f"{record.steps_per_second:.2f}", "wall_time": f"{record.wall_time:.3f}"}
        stamp_ns = self.env.stamp_ns  # the episode's last observation
        msg = _status(names.EPISODE_STATUS_NAME, names.EPISODE_KEYS, values, stamp_ns)
        publish(self._episode_pub, msg, self.context)  # the context may be shut down from outside
        self.recorder.record(names.TOPIC_AGENT_EPISODE, msg, stamp_ns)
        self.recorder.end_episode()


def report(runner: Runner, log: Any) -> None:
    """The paper's tables for what this run did."""
    records = runner.records
    if runner.run.mode == "train":
        log("Table 1 (training): part | episodes | success rate | minimum steps")
        for row in per_part(records, runner.run.episodes_per_part):
            log(f"  {row['part'] + 1} | {row['episodes']} | {row['success_rate']:.0%} | {row['minimum_steps']}")
        if runner.validations:
            log("Validation (greedy, held-out validation arenas): part | episodes | success rate | average steps")
            for entry in runner.validations:
                log(f"  {entry['part']} | {entry['episodes']} | {entry['success_rate']:.0%} | "
                    f"{entry['average_steps']:.2f}")
            log(f"best.pt holds the weights of part {runner.best_validation['part']}")
    summary = summarize(records)
    log(f"Table 2 ({runner.run.mode}): episodes {summary['episodes']} | average steps "
        f"{summary['average_steps']:.2f} | success rate {100 * summary['success_rate']:.1f}% | "
        f"minimum steps {summary['minimum_steps']}")


def _console_log(message: str) -> None:
    print(f"[{names.AGENT_NODE_NAME}] {message}", file=sys.stderr, flush=True)


def spin_quietly(executor: SingleThreadedExecutor) -> None:
    """The background spin: a shutdown from outside ends it without a traceback."""
    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass


def main(args: list[str] | None = None) -> int:
    # Our handlers, not rclpy's: Ctrl-C or SIGTERM interrupts the main thread once and leaves the
    # context valid for the tables, the last status and the bag's close (sar_msgs_py.interrupts).
    with InterruptOnce(name=names.AGENT_NODE_NAME) as interrupts:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except KeyboardInterrupt:
            return 130
        return _run(interrupts)


def _run(interrupts: InterruptOnce) -> int:
    node: AgentNode | None = None
    executor = SingleThreadedExecutor()
    spinner = threading.Thread(target=spin_quietly, args=(executor,), daemon=True)
    code = 0
    try:
        node = AgentNode()
        executor.add_node(node)
        spinner.start()
        dqn = make_config(**node.overrides)
        log = node.get_logger().info
        log(f"run: {node.run_config}")
        log("learner config:\n" + dqn.describe())
        # interrupts.requested too: a KeyboardInterrupt raised inside a __del__ is swallowed by
        # Python, and then the run still ends after its episode instead of running to the end.
        runner = Runner(node.env, node.run_config, dqn, hooks=node, log=log,
                        should_stop=lambda: not rclpy.ok() or interrupts.requested)
        interrupted = False
        try:
            runner.execute()
        except (KeyboardInterrupt, ExternalShutdownException):
            interrupted = True  # Ctrl-C mid-step: still the tables of the episodes done so far
        interrupts.disarm()  # nothing below may be cut short by a second Ctrl-C
        stopped = interrupted or not runner.complete  # shut down from outside before the end
        # A context shut down from outside (not by our signal handlers) can no longer publish to
        # /rosout, and rcl would print an error for every line: then the tables go to stderr alone.
        report(runner, log if rclpy.ok() else _console_log)
        if stopped:
            code = 130
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    except Exception as error:  # noqa: BLE001 - report any failure as a clear line and a non-zero exit
        (node.get_logger().fatal if node else print)(f"agent failed: {type(error).__name__}: {error}")
        code = 1
    finally:
        interrupts.disarm()
        executor.shutdown()
        if spinner.is_alive():  # no thread may be inside rclpy while the node and context go away
            spinner.join(timeout=5.0)
        if node is not None:
            node.recorder.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
