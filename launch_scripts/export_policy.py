"""A run's trained policy, ready to ship: its online weights and learner config, and how it was trained.

    .venv/bin/python launch_scripts/export_policy.py runs/strong_nature sar_agent/policies/strong_nature \
        --command "launch_scripts/paper_protocol.sh strong_nature runs/strong_nature" --commit 0a0fcdd

writes OUTPUT_DIR/policy.pt: ``{"learner": {"config", "online"}, "trained": {"command", "seed", "commit",
"episodes"}}``, a few MB at most, safe for ``torch.load(weights_only=True)`` and taken by any evaluation
(``-p checkpoint:=OUTPUT_DIR/policy.pt``, ``sar_agent.trainer.learner_from_checkpoint``). The replay
buffer, optimizer and target net stay behind. The model card beside it (MODEL_CARD.md) is written by
hand: it states measured results, which this script does not know.

A run trained as an experiment that became a product preset ships as the preset
(``--preset deploy``): its config's name changes, and every other field must equal the preset's.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sar_agent.checkpoint import checkpoint_path, load_checkpoint, save_checkpoint
from sar_agent.dqn import saved_config
from sar_agent.presets import make_config

POLICY_NAME = "policy.pt"


def policy_payload(checkpoint: dict[str, Any], command: str, commit: str) -> dict[str, Any]:
    """What ships of a training checkpoint: the online weights, the config, and how they came about."""
    learner = checkpoint["learner"]
    return {
        "learner": {"config": dict(learner["config"]), "online": learner["online"]},
        "trained": {"command": command, "seed": int(learner["config"]["seed"]), "commit": commit,
                    "episodes": int(checkpoint["next_episode"])},
    }


def as_preset(payload: dict[str, Any], preset: str) -> dict[str, Any]:
    """The payload shipped as product preset ``preset``, which must hold exactly the run's fields."""
    config = saved_config(payload["learner"]["config"])
    wanted = make_config(preset, seed=config.seed)
    differing = [name for name, value in wanted.to_dict().items()
                 if name != "preset" and value != getattr(config, name)]
    if differing:
        raise ValueError(f"the run was not trained as preset {preset}: its {', '.join(differing)} differ")
    return {**payload, "learner": {**payload["learner"], "config": wanted.to_dict()}}


def export_policy(run: Path, output_dir: Path, command: str, commit: str, preset: str = "") -> Path:
    payload = policy_payload(load_checkpoint(checkpoint_path(run)), command, commit)
    if preset:
        payload = as_preset(payload, preset)
    output_dir.mkdir(parents=True, exist_ok=True)
    save_checkpoint(output_dir / POLICY_NAME, payload)  # atomically: never half a policy
    return output_dir / POLICY_NAME


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a finished training run's folder (holds checkpoint.pt)")
    parser.add_argument("output_dir", type=Path, help="where policy.pt goes, e.g. sar_agent/policies/NAME")
    parser.add_argument("--command", required=True, help="the command that trained the run, for the record")
    parser.add_argument("--commit", required=True, help="the commit the run was trained at")
    parser.add_argument("--preset", default="", help="ship as this product preset (trained as an experiment of "
                        "the same fields)")
    args = parser.parse_args(argv)
    if not checkpoint_path(args.run).is_file():
        print(f"{args.run}: no {checkpoint_path(args.run).name}: not a training run", file=sys.stderr)
        return 2
    try:
        path = export_policy(args.run, args.output_dir, args.command, args.commit, args.preset)
    except ValueError as error:
        print(f"{args.run}: {error}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({path.stat().st_size / 2**20:.2f} MiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
