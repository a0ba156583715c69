"""Train on DirectEnv with a tiny config, resumably (used by tests/unit/test_resume.py).

    python tests/train_direct_script.py OUTPUT_DIR EPISODES [sync|async|teacher]

Prints and flushes one line per step ("step EPISODE STEP") and per finished episode ("episode EPISODE
done", after its checkpoint is written), so a test can kill it at a known point.
"""

from __future__ import annotations

import sys
from pathlib import Path

from sar_agent.dqn import DQNConfig
from sar_agent.envs import DirectEnv
from sar_agent.presets import make_config
from sar_agent.trainer import EpisodeRecord, RunConfig, RunHooks, Runner, StepRecord

EPISODES_PER_PART = 4
MAX_STEPS = 25


def tiny_config(update: str = "sync") -> DQNConfig:
    """``update``: sync, async (async_update) or teacher (sync, the planner labelling every step and
    taking some: teacher_labels, teacher_mix)."""
    # buffer_size below the run's 200 steps: the ring wraps and journal segments retire.
    teacher = dict(teacher="planner", teacher_labels=True, teacher_mix=1.0, teacher_mix_episodes=16)
    return make_config("paper", learning_starts=20, buffer_size=120, batch_size=8, target_update_interval=50,
                       episodes_per_part=EPISODES_PER_PART, epsilon_decay_episodes=2, torch_threads=1,
                       async_update=update == "async", **(teacher if update == "teacher" else {}))


def run_config(output_dir: Path, episodes: int) -> RunConfig:
    return RunConfig(episodes=episodes, episodes_per_part=EPISODES_PER_PART, max_steps=MAX_STEPS,
                     output_dir=output_dir)


class Progress(RunHooks):
    def on_step(self, record: StepRecord) -> None:
        print(f"step {record.episode} {record.step}", flush=True)

    def on_episode_saved(self, record: EpisodeRecord) -> None:
        print(f"episode {record.episode} done", flush=True)


def main() -> int:
    output_dir, episodes = Path(sys.argv[1]), int(sys.argv[2])
    update = sys.argv[3] if len(sys.argv) > 3 else "sync"
    env = DirectEnv()
    try:
        Runner(env, run_config(output_dir, episodes), tiny_config(update), hooks=Progress(),
               log=lambda line: print(line, flush=True)).execute()
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
