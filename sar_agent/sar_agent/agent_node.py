"""``agent_node``: the DQN agent as a ROS 2 node, training online over the e-puck topics.

Thin adapter: parameters -> config dataclasses, a ``RosEnv`` on this node, the pure ``Runner`` in
the main thread, and the node spun by an executor in a background thread. Exits 0 once its
episodes are done, 130 when interrupted (the last checkpoint stays valid), 1 on a failure a
restart may cure (a supervisor restarts it: it resumes), 2 on one only its user can cure (a bad
parameter, a full disk): see EXIT_CODES.
"""

from __future__ import annotations

import sys
import threading
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sar_agent.atomic import WriteError
from sar_agent.bag import RecordPolicy
from sar_agent.presets import PRESETS, learner_config
from sar_agent.profiles import PROFILE_KEYS, ROBOT_PROFILES, SIM_TIME_PROFILES, profile
from sar_agent.recording import AGENT_TOPICS, CONTINUE, STOP, EpisodeRecorder, RecordingFailed
from sar_agent.ros_env import COMMAND_TYPES, GraphConflict, RosEnv, RosEnvConfig, publish, recorded_topics
from sar_agent.tables import summarize, table1, table1_cells, table2_cells, text
from sar_agent.task import TaskConfig
from sar_agent.trainer import (
    EVAL_SEED_OFFSET,
    EVAL_STEP_LIMIT,
    MODES,
    TEST_ARENA_SEED,
    TEST_SPLIT,
    TRAIN,
    VALIDATION_SPLIT,
    EpisodeRecord,
    RunConfig,
    RunFolderBusy,
    RunHooks,
    Runner,
    StepRecord,
)
from sar_msgs_py import names, qos
from sar_msgs_py.conversions import seconds_to_time
from sar_msgs_py.interrupts import InterruptOnce
from sar_msgs_py.parameters import ParameterSpec, declare
from sar_sim.arena import LAYOUTS, PAPER_LAYOUT
from sar_sim.randomization import SHIFTS

ALL_CONDITIONS, NOMINAL = "all", "nominal"  # -p shift:=all, -p layout:=all
EXIT_DONE, EXIT_FAILED, EXIT_NEEDS_USER, EXIT_INTERRUPTED = 0, 1, 2, 130
# Failures a restart cannot cure: a parameter or checkpoint that does not fit, a file that cannot
# be written, another graph on the ROS domain, another process running the same mode in the run folder.
NEEDS_USER = (ValueError, FileNotFoundError, WriteError, RecordingFailed, GraphConflict, RunFolderBusy)
EXIT_CODES = {EXIT_DONE: "its episodes are done", EXIT_FAILED: "failed; started again, it resumes",
              EXIT_NEEDS_USER: "a bad parameter or a file it cannot write: restarting will not help",
              EXIT_INTERRUPTED: "interrupted (Ctrl-C, SIGTERM); started again, it resumes"}


def robot_list(value: Any) -> list[str]:
    """``robots`` as absolute namespaces: a list or a comma-separated string ('' / []: one robot,
    the node's own namespace)."""
    items = value if isinstance(value, (list, tuple)) else str(value).split(",")
    namespaces = ["/" + str(item).strip().strip("/") for item in items if str(item).strip().strip("/")]
    if len(set(namespaces)) != len(namespaces):
        raise ValueError(f"robots must not repeat a namespace, got {namespaces}")
    return namespaces


def evaluation_list(value: str, known: Mapping[str, Any], what: str, default: str) -> list[str]:
    """-p shift / -p layout: '' (the default condition), one name, a comma-separated list (``default``
    names the default condition too), or ``all``: the default, then every other. One evaluation each,
    in order; the default is '' in the list."""
    others = [name for name in known if name != default]
    names = [default, *others] if value == ALL_CONDITIONS else [v.strip() for v in value.split(",")]
    names = ["" if name == default else name for name in names]
    unknown = [name for name in names if name and name not in known]
    if unknown or len(set(names)) != len(names):
        raise ValueError(f"{what} must be '', {ALL_CONDITIONS}, or a list of distinct names of {', '.join(others)} "
                         f"(and {default}), got '{value}'")
    return names


def shift_list(value: str) -> list[str]:
    """-p shift: nominal, then every shift of the suite with ``all``."""
    return evaluation_list(value, SHIFTS, "shift", NOMINAL)


def layout_list(value: str) -> list[str]:
    """-p layout: the paper's, then every other layout with ``all``; each with every shift of -p shift."""
    return evaluation_list(value, LAYOUTS, "layout", PAPER_LAYOUT)


STATUS_PERIOD_SEC = 1.0
_RUN, _ENV, _SIM_PROFILE = RunConfig(), RosEnvConfig(), profile("sar_sim")
# Every parameter of agent_node, in declaration order (docs/parameters.md is generated from these
# tables). robot_profile comes first: it sets the defaults of PROFILE_KEYS (here: sar_sim's).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("robot_profile", "sar_sim", "whose topics and conventions: " + " | ".join(ROBOT_PROFILES)
                  + " (sets the defaults of " + ", ".join(PROFILE_KEYS) + ")"),
    ParameterSpec("mode", _RUN.mode, " | ".join(MODES) + " (baseline: the hand-written camera-only "
                  "controller); exits " + "; ".join(
        f"{code} when {meaning}" if code == EXIT_DONE else f"{code}: {meaning}"
        for code, meaning in EXIT_CODES.items())),
    ParameterSpec("preset", "paper", "learner preset: " + " | ".join(PRESETS)),
    ParameterSpec("experiment", "", "a registered experiment instead of the preset: a name in "
                  "sar_agent/experiments/ (package data, from any working directory) or a path to its YAML"),
    ParameterSpec("episodes", _RUN.episodes, "training episodes", 0, 100_000),
    ParameterSpec("episodes_per_part", _RUN.episodes_per_part, "epsilon restarts every part (decays over its "
                  "first half)", 1, 100_000),
    ParameterSpec("eval_episodes", _RUN.eval_episodes, "episodes of eval and random", 0, 100_000),
    ParameterSpec("max_steps", 0, f"step limit; 0 = 1000 in training, {EVAL_STEP_LIMIT} in evaluation (paper)",
                  0, 1_000_000),
    ParameterSpec("checkpoint", "", "weights to evaluate; '' = output_dir/checkpoint.pt"),
    ParameterSpec("output_dir", "runs/default", "run folder: checkpoint, replay journal, CSV logs, summaries"),
    ParameterSpec("seed", _RUN.seed, "run seed: training arenas (seed, episode) and the learner", 0, 2**31 - 1),
    ParameterSpec("eval_seed", _RUN.eval_seed, "evaluation arenas; -1 = the split's", -1, 2**31 - 1),
    ParameterSpec("split", _RUN.split, f"evaluation arenas when eval_seed is -1: {VALIDATION_SPLIT} (seed + "
                  f"{EVAL_SEED_OFFSET}, the arenas every preset was chosen on) | {TEST_SPLIT} (seed {TEST_ARENA_SEED}, "
                  "held out from every choice)"),
    ParameterSpec("eval_epsilon", _RUN.eval_epsilon, "exploration in evaluation (0: greedy)", 0.0, 1.0),
    ParameterSpec("shift", "", "eval: the simulator's shift (" + " | ".join(SHIFTS) + "), a comma-separated list "
                  f"of them and '{NOMINAL}', or '{ALL_CONDITIONS}' (nominal, then every shift): one evaluation each"),
    ParameterSpec("layout", "", "where the victim and the robot go (" + " | ".join(LAYOUTS) + "; '' = "
                  f"{PAPER_LAYOUT}): train: the learner's training layout instead of the preset's; otherwise a "
                  f"layout, a comma-separated list or '{ALL_CONDITIONS}': one evaluation each, each with every shift"),
    ParameterSpec("robots", "", "namespaces of several robots stepped together by this one learner, comma-separated "
                  "(/robot0,/robot1) or a list; '' = one robot, in the node's own namespace", any_type=True),
    ParameterSpec("round_episodes", 0, "several robots: episodes handed out between two checkpoints (never across "
                  "a part's end); 0 = 1 for one robot, 25 for several", 0, 1_000_000),
    ParameterSpec("reach_distance", TaskConfig().reach_distance, "m, success radius, centre to centre", 0.05, 1.0),
    ParameterSpec("record", "light", "all | light (frames every frames_every-th training episode and in every "
                  "evaluation) | eval_only | off", any_type=True),  # `-p record:=off` arrives as YAML false
    ParameterSpec("frames_every", 25, "light: camera frames on every Nth training episode", 1, 1_000_000),
    ParameterSpec("on_record_error", CONTINUE, f"a bag write that fails (full disk): {CONTINUE} (recording stops, "
                  f"the run goes on; its summary says from which episode bags are missing) | {STOP} (the run stops)"),
    ParameterSpec("bag_dir", "", "bag folder; '' = bags/<run name>/<train|eval_N|random_N>"),
    ParameterSpec("control_mode", _SIM_PROFILE["control_mode"], "lockstep | realtime (must match sim_node's mode)"),
    ParameterSpec("control_period", _ENV.control_period, "s of sim time per action in realtime mode", 0.01, 10.0),
    ParameterSpec("reset_mode", _SIM_PROFILE["reset_mode"], "service (sim_node builds each arena) | manual "
                  "(a real robot: reset stops it and waits for a call of ~/episode_ready)"),
    ParameterSpec("image_topic", _SIM_PROFILE["image_topic"], "camera frames: sensor_msgs/Image of any size in "
                  "rgb8, bgr8, rgba8, bgra8, mono8, yuv422 or yuv422_yuy2"),
    ParameterSpec("image_transport", _SIM_PROFILE["image_transport"], "raw | compressed "
                  "(sensor_msgs/CompressedImage, JPEG or PNG, on image_topic/compressed)"),
    ParameterSpec("camera_info_topic", _SIM_PROFILE["camera_info_topic"], "read once: a camera unlike the trained "
                  "one is reported"),
    ParameterSpec("odom_topic", _SIM_PROFILE["odom_topic"], "robot pose (nav_msgs/Odometry): ground truth or "
                  "motion capture"),
    ParameterSpec("victim_topic", _SIM_PROFILE["victim_topic"], "victim pose (geometry_msgs/PoseStamped)"),
    ParameterSpec("command_topic", _SIM_PROFILE["command_topic"], "where commands go"),
    ParameterSpec("command_type", _SIM_PROFILE["command_type"], " | ".join(COMMAND_TYPES) + " (wheels: "
                  "Float64MultiArray [left, right] rad/s); '' = wheels on a wheel_velocities topic, else twist"),
    ParameterSpec("wheel_radius", _SIM_PROFILE["wheel_radius"], "m, the driver's, for twist commands", 0.001, 1.0),
    ParameterSpec("wheel_separation", _SIM_PROFILE["wheel_separation"], "m, the driver's, for twist commands",
                  0.001, 1.0),
    ParameterSpec("sync", _ENV.sync, "exact (image and poses of one stamp) | latest (each image with the newest "
                  "poses); '' = exact in lockstep, latest in realtime"),
    ParameterSpec("pose_max_age", _ENV.pose_max_age, "s, latest sync: the oldest robot pose an image is paired with",
                  0.001, 60.0),
    ParameterSpec("trained_horizontal_fov", _ENV.trained_horizontal_fov, "rad, the policy's camera: a robot camera "
                  "unlike it is reported", 0.1, 3.0),
    ParameterSpec("observation_timeout", _ENV.observation_timeout, "wall s before a step is given up: the "
                  "simulator counts as lost, and the episode runs again from its start once it is back", 0.01, 600.0),
    ParameterSpec("reconnect_timeout", _RUN.reconnect_timeout, "wall s the run waits for a lost simulator (with "
                  "back-off), then fails (exit 1; it resumes when started again)", 0.0, 1e6),
    ParameterSpec("service_timeout", _ENV.service_timeout, "wall s for one call of the simulator's reset or "
                  "parameter service (asked again every 2 s)", 0.1, 600.0),
    ParameterSpec("stale_endpoint_grace", _ENV.stale_endpoint_grace, "wall s a second camera, odometry or command "
                  "publisher may stay on the graph (a node that died stays until its DDS lease ends) before the "
                  "run stops", 0.0, 600.0),
    ParameterSpec("launch_id", _RUN.launch_id, "eval / random: started again with the same launch_id (a "
                  "supervisor's restart), an evaluation resumes where it stopped; '' = from its start "
                  "(sar_launch.py sets one per launch)"),
    ParameterSpec("observation_poll_period", _ENV.observation_poll_period, "wall s a step polls for its "
                  "observation before it blocks (0 = block)", 0.0, 1.0),
    ParameterSpec("image_width", _ENV.image_width, "px, the network's input (frames are cropped to its aspect and "
                  "area-resized)", 17, 1280),
    ParameterSpec("image_height", _ENV.image_height, "px, the network's input", 17, 960),
)
# Learner fields a parameter may override. The unset default lies outside the field's valid values
# and keeps the preset's; any other value goes to DQNConfig, which refuses what it cannot take
# (learning_rate 0, gamma -0.5) with a clear error.
LEARNER_OVERRIDES: tuple[ParameterSpec, ...] = (
    ParameterSpec("learning_starts", -1, "env steps before learning; -1 = the preset's", -1, 10_000_000),
    ParameterSpec("gamma", -1.0, "discount factor; -1 = the preset's", -1.0, 1.0),
    ParameterSpec("learning_rate", -1.0, "Adam step size; -1 = the preset's", -1.0, 1.0),
    ParameterSpec("train_frequency", 0, "env steps per gradient step; 0 = the preset's", 0, 1000),
    ParameterSpec("validation_episodes", -1, "greedy validation episodes after each part (model selection, "
                  "best.pt); -1 = the preset's", -1, 100_000),
)


def _status(name: str, keys: tuple[str, ...], values: dict[str, Any], stamp_ns: int) -> DiagnosticArray:
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=name)
    status.values = [KeyValue(key=k, value=str(values[k])) for k in keys]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = seconds_to_time(stamp_ns / 1e9)
    return msg


class AgentNode(Node, RunHooks):
    def __init__(self) -> None:
        super().__init__(names.AGENT_NODE_NAME)
        self.runs, self.env_config, self.overrides = self._declare_parameters()
        self._step_pub = self.create_publisher(DiagnosticArray, names.TOPIC_AGENT_STEP, qos.AGENT_STATE_QOS)
        self._episode_pub = self.create_publisher(DiagnosticArray, names.TOPIC_AGENT_EPISODE,
                                                  qos.AGENT_STATE_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, names.TOPIC_AGENT_STATUS, qos.AGENT_STATE_QOS)
        self.runner: Runner | None = None  # the run under way, whose summary notes where recording stopped
        # One robot: its env on this node. Several: one node per robot in its namespace (so every
        # relative name resolves there, as for one robot), one env and one bag each.
        self.robot_nodes: list[Node] = [self._robot_node(ns) for ns in self.robot_namespaces] or [self]
        self.recorders = [EpisodeRecorder(self._robot_bag_folder(ns), self.record_policy,
                                          recorded_topics(self.env_config), self._bag_names(node),
                                          log_error=self.get_logger().error)
                          for node, ns in zip(self.robot_nodes, self.robot_namespaces or [""])]
        self.envs = [RosEnv(node, self.env_config, TaskConfig(reach_distance=self.reach_distance),
                            tap=recorder.record, robot_name=ns or "")
                     for node, recorder, ns in zip(self.robot_nodes, self.recorders, self.robot_namespaces or [""])]
        if len(self.envs) > 1 and self.get_parameter("use_sim_time").value:
            self.get_logger().warn("several robots publish no common /clock (sim_node publish_clock:=false): "
                                   "this node's clock stands still with use_sim_time; each robot's time is its own "
                                   "observation stamps")
        self.episodes_done: Counter[str] = Counter()
        self._episode_messages: dict[tuple[str, int], DiagnosticArray] = {}  # finished, until checkpointed
        self.create_timer(STATUS_PERIOD_SEC, self.publish_status)
        if self.robot_profile in SIM_TIME_PROFILES - {"sar_sim"} and not self.get_parameter("use_sim_time").value:
            self.get_logger().warn(f"robot_profile {self.robot_profile} runs on the simulator's /clock: start the "
                                   "agent with -p use_sim_time:=true, or its command stamps are wall time")

    @property
    def env(self) -> RosEnv:
        """The first robot's env (the only one unless ``robots`` lists several)."""
        return self.envs[0]

    @property
    def recorder(self) -> EpisodeRecorder:
        return self.recorders[0]

    def _robot_node(self, namespace: str) -> Node:
        # Not the process's command line (its -p and -r are this node's); the clock setting is shared.
        return Node(names.AGENT_NODE_NAME, namespace=namespace, context=self.context, use_global_arguments=False,
                    parameter_overrides=[self.get_parameter("use_sim_time")])

    def _bag_names(self, robot_node: Node) -> Callable[[str], str]:
        """Topic names as they are on the graph: the robot's in its namespace, agent/* as this node publishes them."""
        return lambda name: (self.resolve_topic_name(name) if name in AGENT_TOPICS
                             else robot_node.resolve_topic_name(name))

    def _robot_bag_folder(self, namespace: str) -> Path:
        return self.bag_folder / namespace.strip("/") if namespace else self.bag_folder

    @property
    def run_config(self) -> RunConfig:
        """The first (with shift:=all, the nominal) run of this invocation."""
        return self.runs[0]

    def _declare_parameters(self) -> tuple[list[RunConfig], RosEnvConfig, dict[str, Any]]:
        self.robot_profile = str(declare(self, PARAMETERS[0]))
        robot = profile(self.robot_profile)
        p = {spec.name: declare(self, spec, robot.get(spec.name)) for spec in PARAMETERS[1:]}
        learner = {spec.name: value for spec in LEARNER_OVERRIDES if (value := declare(self, spec)) != spec.default}
        shifts = shift_list(str(p["shift"]))
        training = str(p["mode"]) == TRAIN
        layouts = [str(p["layout"])] if training else layout_list(str(p["layout"]))
        if training and p["layout"]:
            learner["layout"] = str(p["layout"])  # the learner's field: its checkpoint says what it trained on
        self.reach_distance = float(p["reach_distance"])
        self.record_policy = RecordPolicy(mode="off" if p["record"] is False else str(p["record"]),
                                          frames_every=int(p["frames_every"]))
        self.on_record_error = str(p["on_record_error"])
        if self.on_record_error not in (CONTINUE, STOP):
            raise ValueError(f"on_record_error must be {CONTINUE} or {STOP}, got '{self.on_record_error}'")
        run = RunConfig(mode=str(p["mode"]), episodes=int(p["episodes"]), episodes_per_part=int(p["episodes_per_part"]),
                        eval_episodes=int(p["eval_episodes"]), max_steps=int(p["max_steps"]), seed=int(p["seed"]),
                        eval_seed=int(p["eval_seed"]), eval_epsilon=float(p["eval_epsilon"]),
                        output_dir=Path(p["output_dir"]), checkpoint=Path(p["checkpoint"]) if p["checkpoint"] else None,
                        shift=shifts[0], layout="" if training else layouts[0], split=str(p["split"]),
                        reconnect_timeout=float(p["reconnect_timeout"]),
                        launch_id=str(p["launch_id"]), round_episodes=int(p["round_episodes"]))
        self.robot_namespaces = robot_list(p["robots"])
        runs = [replace(run, layout=layout, shift=shift) for layout in ([""] if training else layouts)
                for shift in shifts]
        env = RosEnvConfig(
            image_width=int(p["image_width"]), image_height=int(p["image_height"]), mode=str(p["control_mode"]),
            control_period=float(p["control_period"]), observation_timeout=float(p["observation_timeout"]),
            service_timeout=float(p["service_timeout"]), stale_endpoint_grace=float(p["stale_endpoint_grace"]),
            observation_poll_period=float(p["observation_poll_period"]), reset_mode=str(p["reset_mode"]),
            wheel_radius=float(p["wheel_radius"]), wheel_separation=float(p["wheel_separation"]), sync=str(p["sync"]),
            pose_max_age=float(p["pose_max_age"]), trained_horizontal_fov=float(p["trained_horizontal_fov"]),
            **{key: str(p[key]) for key in ("image_topic", "image_transport", "camera_info_topic", "odom_topic",
                                            "victim_topic", "command_topic", "command_type")})
        per_part = int(p["episodes_per_part"])
        overrides: dict[str, Any] = {"preset": str(p["preset"]),
                                     **({"experiment": p["experiment"]} if p["experiment"] else {}),
                                     "seed": int(p["seed"]), "image_shape": (int(p["image_height"]),
                                                                           int(p["image_width"]), 3),
                                     # The paper decays epsilon over the first half of each part.
                                     "episodes_per_part": per_part, "epsilon_decay_episodes": per_part // 2,
                                     **learner}
        # One bag for the whole invocation; with several shifts its episodes say which they ran.
        suite = replace(run, shift="", layout=layouts[0] if len(layouts) == 1 and not training else "")
        stem = suite.run_stem + "_shifts" if len(runs) > 1 else run.run_stem
        self.bag_folder = Path(p["bag_dir"]) if p["bag_dir"] else Path("bags") / run.output_dir.name / stem
        return runs, env, overrides

    # --- hooks: live state for plots and recorders -------------------------------------------
    def on_run_start(self, mode: str, first_episode: int) -> None:
        for recorder in self.recorders:
            recorder.start(first_episode > 0, mode, first_episode)  # the invocation's first run opens its bag
        self._check_recording()

    def on_episode_start(self, mode: str, episode: int, robot: int = 0) -> None:
        self.recorders[robot].begin_episode(mode, episode)
        self._check_recording()

    def on_episode_broken(self, mode: str, episode: int, robot: int = 0) -> None:
        self.recorders[robot].discard_episode(mode, episode)

    def _check_recording(self) -> None:
        """A bag write failed (in whichever thread): noted once in the run's summary, and with
        on_record_error:=stop the run stops here, in the training thread."""
        runner = self.runner
        recorder = next((r for r in self.recorders if r.failure), None)
        if recorder is None or runner is None:
            return
        stopped = runner.faults["recording_stopped"]
        if not stopped or stopped[-1]["error"] != recorder.failure:
            mode, episode = recorder.stopped_at or ("", -1)
            stopped.append({"mode": mode, "episode": episode, "error": recorder.failure})
        if self.on_record_error == STOP:
            raise RecordingFailed(recorder.failure)

    def on_step(self, record: StepRecord) -> None:
        values = {"mode": record.mode, "episode": record.episode, "step": record.step, "action": record.action,
                  "reward": f"{record.reward:.6f}", "epsilon": f"{record.epsilon:.4f}",
                  "q_values": ",".join(f"{q:.5f}" for q in record.q_values),
                  "distance": f"{record.distance:.5f}", "robot": self._robot_label(record.robot)}
        msg = _status(names.STEP_STATUS_NAME, names.STEP_KEYS, values, record.stamp_ns)
        publish(self._step_pub, msg, self.context)  # the context may be shut down from outside
        self.recorders[record.robot].record(names.TOPIC_AGENT_STEP, msg, record.stamp_ns)
        self._check_recording()

    def _robot_label(self, robot: int) -> str:
        """A robot's namespace in agent/* records ('' for the single robot in the node's namespace)."""
        return self.robot_namespaces[robot] if self.robot_namespaces else ""

    def on_episode_done(self, record: EpisodeRecord) -> None:
        """The episode's record goes into its bag file, which closes: before its robot starts the
        next episode (several robots), and before the checkpoint."""
        values = {"mode": record.mode, "part": record.part, "episode": record.episode, "steps": record.steps,
                  "success": int(record.success), "return": f"{record.episode_return:.6f}",
                  "epsilon": f"{record.epsilon:.4f}", "loss": f"{record.loss:.6f}",
                  "arena_seed": record.arena_seed, "arena_index": record.arena_index,
                  "steps_per_second": f"{record.steps_per_second:.2f}", "wall_time": f"{record.wall_time:.3f}",
                  "shift": record.shift, "robot": self._robot_label(record.robot), "layout": record.layout}
        stamp_ns = self.envs[record.robot].stamp_ns  # the episode's last observation
        msg = _status(names.EPISODE_STATUS_NAME, names.EPISODE_KEYS, values, stamp_ns)
        self._episode_messages[(record.mode, record.episode)] = msg
        self.recorders[record.robot].record(names.TOPIC_AGENT_EPISODE, msg, stamp_ns)
        self.recorders[record.robot].end_episode()
        self._check_recording()

    def on_episode_saved(self, record: EpisodeRecord) -> None:
        """agent/episode, once the checkpoint holds the episode."""
        msg = self._episode_messages.pop((record.mode, record.episode), None)
        if msg is not None:
            publish(self._episode_pub, msg, self.context)  # the context may be shut down from outside
        self.episodes_done[record.mode] += 1
        self._check_recording()

    def publish_status(self) -> None:
        """agent/status: what the env counted (frames, rejected messages, timeouts, commands), the
        camera check, and episodes done; a robot's problems show here while it runs."""
        values = {**{f"episodes_{mode}": n for mode, n in self.episodes_done.items()},
                  "robot_profile": self.robot_profile}
        for env in self.envs:  # several robots: each one's counters under its namespace
            values.update({f"{env.robot_name}/{k}" if len(self.envs) > 1 else k: v for k, v in env.counters.items()})
        camera = self.env.camera
        if camera is not None:
            values.update(camera=f"{camera.width}x{camera.height}", camera_fov=f"{camera.cropped_fov:.3f}")
        status = DiagnosticStatus(level=DiagnosticStatus.WARN if camera and camera.warnings() else DiagnosticStatus.OK,
                                  name=names.STATUS_NAME, message=self.run_config.mode)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(values.items())]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = seconds_to_time(max(env.stamp_ns for env in self.envs) / 1e9)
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
    label = (runner.run.mode + (f", layout {runner.run.layout}" if runner.run.layout else "")
             + (f", shift {runner.run.shift}" if runner.run.shift else ""))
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
        for each in node.robot_nodes:
            executor.add_node(each)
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
                runners.append(Runner(node.envs, run, dqn, hooks=node, log=log, should_stop=stop_asked))
                node.runner = runners[-1]
                runners[-1].execute()
                if not runners[-1].complete:
                    break
        except (KeyboardInterrupt, ExternalShutdownException):
            interrupted = True  # Ctrl-C mid-step: still the tables of the episodes done so far
        except RuntimeError:
            # A Ctrl-C that lands while pybind11 converts the arguments of an rclpy call comes out
            # as RuntimeError("Unable to convert call argument ..."), not as KeyboardInterrupt.
            if not interrupts.requested:
                raise
            interrupted = True
        interrupts.disarm()  # nothing below may be cut short by a second Ctrl-C
        stopped = interrupted or len(runners) < len(node.runs) or not runners[-1].complete
        # A context shut down from outside (not by our signal handlers) can no longer publish to
        # /rosout, and rcl would print an error for every line: then the tables go to stderr alone.
        for runner in runners:
            report(runner, log if rclpy.ok() else _console_log)
        if stopped:
            code = EXIT_INTERRUPTED
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_INTERRUPTED
    except Exception as error:  # noqa: BLE001 - report any failure as a clear line and a non-zero exit
        (node.get_logger().fatal if node else print)(f"agent failed: {type(error).__name__}: {error}")
        code = EXIT_NEEDS_USER if isinstance(error, NEEDS_USER) else EXIT_FAILED
    finally:
        interrupts.disarm()
        executor.shutdown()
        if spinner.is_alive():  # no thread may be inside rclpy while the node and context go away
            spinner.join(timeout=5.0)
        if node is not None:
            for recorder in node.recorders:
                recorder.close()
            for each in node.robot_nodes:
                each.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
