"""``agent_node``: the DQN agent as a ROS 2 node, training online over the e-puck topics.

Thin adapter: parameters -> config dataclasses, a ``RosEnv`` on this node, the pure ``Runner`` in
the main thread, and the node spun by an executor in a background thread. Exits 0 once its
episodes are done, 1 on failure, 130 when interrupted (the last checkpoint stays valid).
"""

from __future__ import annotations

import sys
import threading
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sar_agent.bag import RecordPolicy
from sar_agent.presets import PRESETS, learner_config
from sar_agent.profiles import PROFILE_KEYS, ROBOT_PROFILES, SIM_TIME_PROFILES, profile
from sar_agent.recording import EpisodeRecorder
from sar_agent.ros_env import COMMAND_TYPES, RosEnv, RosEnvConfig, publish, recorded_topics
from sar_agent.task import TaskConfig
from sar_agent.tables import summarize, table1, table1_cells, table2_cells, text
from sar_agent.trainer import EpisodeRecord, Runner, RunConfig, StepRecord
from sar_msgs_py import names, qos
from sar_msgs_py.conversions import seconds_to_time
from sar_msgs_py.interrupts import InterruptOnce
from sar_sim.randomization import SHIFTS

ALL_SHIFTS, NOMINAL = "all", "nominal"


def shift_list(value: str) -> list[str]:
    """-p shift: '' (nominal), a shift, a comma-separated list (``nominal`` for the unshifted
    evaluation), or ``all``: nominal, then every shift of the suite. One evaluation each, in order."""
    names = ["", *SHIFTS] if value == ALL_SHIFTS else [v.strip() for v in value.split(",")]
    names = ["" if name == NOMINAL else name for name in names]
    unknown = [name for name in names if name and name not in SHIFTS]
    if unknown or len(set(names)) != len(names):
        raise ValueError(f"shift must be '', {ALL_SHIFTS}, or a list of distinct shifts of {', '.join(SHIFTS)} "
                         f"(and {NOMINAL}), got '{value}'")
    return names
STATUS_PERIOD_SEC = 1.0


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
        self.runs, self.env_config, self.overrides = self._declare_parameters()
        self._step_pub = self.create_publisher(DiagnosticArray, names.TOPIC_AGENT_STEP, qos.AGENT_STATE_QOS)
        self._episode_pub = self.create_publisher(DiagnosticArray, names.TOPIC_AGENT_EPISODE,
                                                  qos.AGENT_STATE_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, names.TOPIC_AGENT_STATUS, qos.AGENT_STATE_QOS)
        self.recorder = EpisodeRecorder(self.bag_folder, self.record_policy, recorded_topics(self.env_config),
                                        self.resolve_topic_name)
        self.env = RosEnv(self, self.env_config, TaskConfig(reach_distance=self.reach_distance),
                          tap=self.recorder.record)
        self.episodes_done: Counter[str] = Counter()
        self.create_timer(STATUS_PERIOD_SEC, self.publish_status)
        if self.robot_profile in SIM_TIME_PROFILES - {"sar_sim"} and not self.get_parameter("use_sim_time").value:
            self.get_logger().warn(f"robot_profile {self.robot_profile} runs on the simulator's /clock: start the "
                                   "agent with -p use_sim_time:=true, or its command stamps are wall time")

    @property
    def run_config(self) -> RunConfig:
        """The first (with shift:=all, the nominal) run of this invocation."""
        return self.runs[0]

    def _declare(self, name: str, default: Any, description: str, **descriptor: Any) -> Any:
        """A read-only parameter; ``descriptor`` adds ranges or dynamic typing."""
        return self.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                         read_only=True, **descriptor)).value

    def _declare_parameters(self) -> tuple[list[RunConfig], RosEnvConfig, dict[str, Any]]:
        d = RunConfig()
        self.robot_profile = str(self._declare("robot_profile", "sar_sim", "whose topics and conventions: "
                                               + " | ".join(ROBOT_PROFILES) + " (sets the defaults of "
                                               + ", ".join(PROFILE_KEYS) + ")"))
        robot = profile(self.robot_profile)
        mode = self._declare("mode", d.mode, "train | eval | random")
        preset = self._declare("preset", "paper", f"learner preset: {' | '.join(PRESETS)}")
        experiment = str(self._declare("experiment", "", "a registered experiment instead of the preset: a name "
                                       "in launch_scripts/experiments/ (relative to the working directory) or a "
                                       "path to its YAML; '' = the preset"))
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
        shift = str(self._declare("shift", "", "eval: the simulator's shift (" + " | ".join(SHIFTS) + "), a comma-"
                                  f"separated list of them and '{NOMINAL}', or '{ALL_SHIFTS}' (nominal, then "
                                  "every shift): one evaluation each; '' = nominal"))
        shifts = shift_list(shift)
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
        control_mode = self._declare("control_mode", robot["control_mode"],
                                     "lockstep | realtime (must match sim_node's mode)")
        control_period = self._declare("control_period", e.control_period, "s per action in realtime mode",
                                       **_float(0.01, 10.0))
        reset_mode = self._declare("reset_mode", robot["reset_mode"], "service (sim_node builds each arena) | "
                                   "manual (a real robot: reset waits for a call of ~/episode_ready)")
        topics = {key: str(self._declare(key, robot[key], description)) for key, description in (
            ("image_topic", "camera frames (sensor_msgs/Image, any size, rgb8 bgr8 rgba8 bgra8 mono8 yuv422)"),
            ("image_transport", "raw | compressed (sensor_msgs/CompressedImage on image_topic/compressed)"),
            ("camera_info_topic", "read once: a camera unlike the trained one is reported"),
            ("odom_topic", "robot pose (nav_msgs/Odometry): ground truth or motion capture"),
            ("victim_topic", "victim pose (geometry_msgs/PoseStamped)"),
            ("command_topic", "where commands go"),
            ("command_type", " | ".join(COMMAND_TYPES) + " (wheels: Float64MultiArray [left, right] rad/s); "
             "'' = wheels on a wheel_velocities topic, else twist"))}
        wheel_radius = self._declare("wheel_radius", robot["wheel_radius"], "m, the driver's, for twist commands",
                                     **_float(0.001, 1.0))
        wheel_separation = self._declare("wheel_separation", robot["wheel_separation"],
                                         "m, the driver's, for twist commands", **_float(0.001, 1.0))
        sync = self._declare("sync", e.sync, "exact (one stamp for image and poses) | latest (each image with the "
                             "newest poses); '' = exact in lockstep, latest in realtime")
        pose_max_age = self._declare("pose_max_age", e.pose_max_age, "s, latest sync: oldest robot pose taken",
                                     **_float(0.001, 60.0))
        fov = self._declare("trained_horizontal_fov", e.trained_horizontal_fov,
                            "rad, the policy's camera: a robot camera unlike it is reported", **_float(0.1, 3.0))
        timeout = self._declare("observation_timeout", e.observation_timeout, "s before a step is given up",
                                **_float(0.01, 600.0))
        poll = self._declare("observation_poll_period", e.observation_poll_period,
                             "s a step polls for its observation before it blocks (0 = block)", **_float(0.0, 1.0))
        width = self._declare("image_width", e.image_width, "px, the network's input (frames are cropped to its "
                              "aspect and area-resized)", **_int(17, 1280))
        height = self._declare("image_height", e.image_height, "px, the network's input", **_int(17, 960))
        run = RunConfig(mode=str(mode), episodes=int(episodes), episodes_per_part=int(per_part_),
                        eval_episodes=int(eval_episodes), max_steps=int(max_steps), seed=int(seed),
                        eval_seed=int(eval_seed), eval_epsilon=float(eval_epsilon), output_dir=Path(output_dir),
                        checkpoint=Path(checkpoint) if checkpoint else None, shift=shifts[0])
        runs = [replace(run, shift=name) for name in shifts]
        env = RosEnvConfig(image_width=int(width), image_height=int(height), mode=str(control_mode),
                           control_period=float(control_period), observation_timeout=float(timeout),
                           observation_poll_period=float(poll), reset_mode=str(reset_mode),
                           wheel_radius=float(wheel_radius), wheel_separation=float(wheel_separation),
                           sync=str(sync), pose_max_age=float(pose_max_age), trained_horizontal_fov=float(fov),
                           **topics)
        overrides: dict[str, Any] = {"preset": str(preset), **({"experiment": experiment} if experiment else {}),
                                     "seed": int(seed),
                                     "image_shape": (int(height), int(width), 3),
                                     "episodes_per_part": int(per_part_),
                                     # The paper decays epsilon over the first half of each part.
                                     "epsilon_decay_episodes": int(per_part_) // 2,
                                     **learner_overrides}
        # One bag for the whole invocation; with several shifts its episodes say which they ran.
        stem = replace(run, shift="").run_stem + "_shifts" if len(runs) > 1 else run.run_stem
        self.bag_folder = Path(bag_dir) if bag_dir else Path("bags") / run.output_dir.name / stem
        return runs, env, overrides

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
                  "steps_per_second": f"{record.steps_per_second:.2f}", "wall_time": f"{record.wall_time:.3f}",
                  "shift": record.shift}
        stamp_ns = self.env.stamp_ns  # the episode's last observation
        msg = _status(names.EPISODE_STATUS_NAME, names.EPISODE_KEYS, values, stamp_ns)
        publish(self._episode_pub, msg, self.context)  # the context may be shut down from outside
        self.recorder.record(names.TOPIC_AGENT_EPISODE, msg, stamp_ns)
        self.recorder.end_episode()
        self.episodes_done[record.mode] += 1

    def publish_status(self) -> None:
        """agent/status: what the env counted (frames, rejected messages, timeouts, commands), the
        camera check, and episodes done; a robot's problems show here while it runs."""
        values = {**{f"episodes_{mode}": n for mode, n in self.episodes_done.items()}, **self.env.counters,
                  "robot_profile": self.robot_profile}
        camera = self.env.camera
        if camera is not None:
            values.update(camera=f"{camera.width}x{camera.height}", camera_fov=f"{camera.cropped_fov:.3f}")
        status = DiagnosticStatus(level=DiagnosticStatus.WARN if camera and camera.warnings() else DiagnosticStatus.OK,
                                  name=names.STATUS_NAME, message=self.run_config.mode)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(values.items())]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = seconds_to_time(self.env.stamp_ns / 1e9)
        try:
            self._status_pub.publish(msg)
        except Exception:  # noqa: BLE001 - a context shut down under the timer: the status is not worth an error
            pass


def report(runner: Runner, log: Any) -> None:
    """The paper's tables for what this run did (sar_agent.tables, as bag_report prints them)."""
    records = runner.records
    if runner.run.mode == "train":
        log(f"Table 1 (training, per part of {runner.run.episodes_per_part} episodes):")
        for line in text(*table1_cells(table1(records, runner.run.episodes_per_part), with_paper=True)):
            log("  " + line)
        if runner.validations:
            log("Validation (greedy, held-out validation arenas), after each part:")
            head, body = table2_cells([{**entry, "mode": f"after part {entry['part']}"}
                                       for entry in runner.validations])
            for line in text(head, body):
                log("  " + line)
            log(f"best.pt holds the weights of part {runner.best_validation['part']}")
    label = runner.run.mode + (f", shift {runner.run.shift}" if runner.run.shift else "")
    head, (cells,) = table2_cells([{"mode": label, **summarize(records)}])
    log(f"Table 2 ({label}): " + " | ".join(f"{h} {c}" for h, c in zip(head[1:], cells[1:])))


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
        dqn = learner_config(**node.overrides)
        log = node.get_logger().info
        log("learner config:\n" + dqn.describe())
        # interrupts.requested too: a KeyboardInterrupt raised inside a __del__ is swallowed by
        # Python, and then the run still ends after its episode instead of running to the end.
        stop_asked = lambda: not rclpy.ok() or interrupts.requested  # noqa: E731
        runners: list[Runner] = []
        interrupted = False
        try:
            for run in node.runs:  # one, or with shift:=all the nominal evaluation and one per shift
                log(f"run: {run}")
                runners.append(Runner(node.env, run, dqn, hooks=node, log=log, should_stop=stop_asked))
                runners[-1].execute()
                if not runners[-1].complete:
                    break
        except (KeyboardInterrupt, ExternalShutdownException):
            interrupted = True  # Ctrl-C mid-step: still the tables of the episodes done so far
        interrupts.disarm()  # nothing below may be cut short by a second Ctrl-C
        stopped = interrupted or len(runners) < len(node.runs) or not runners[-1].complete
        # A context shut down from outside (not by our signal handlers) can no longer publish to
        # /rosout, and rcl would print an error for every line: then the tables go to stderr alone.
        for runner in runners:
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
