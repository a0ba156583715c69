from setuptools import setup

PACKAGE = "sar_agent"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE, f"{PACKAGE}.bag", f"{PACKAGE}.dqn", f"{PACKAGE}.run", f"{PACKAGE}.ros"],
    # The experiments registry (presets.EXPERIMENTS_DIR), found beside the module wherever it runs.
    package_data={PACKAGE: ["experiments/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["config/agent.yaml"]),
        (f"share/{PACKAGE}/launch", ["launch/train.launch.py"]),
        # Trained policies (weights and config, loaded with weights_only=True) and their model cards.
        *((f"share/{PACKAGE}/policies/{name}", [f"policies/{name}/policy.pt", f"policies/{name}/MODEL_CARD.md"])
          for name in ("strong", "strong_nature", "deploy")),
    ],
    install_requires=["setuptools", "numpy", "torch", "gymnasium", "mcap", "mcap-ros2-support",
                      "matplotlib", "pillow", "pyyaml", "tensorboard"],
    python_requires=">=3.10",
    zip_safe=False,
    description="Camera-only DQN agent node, MCAP recorder and bag analysis for sar",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "agent_node = sar_agent.agent_node:main",
            "bag_report = sar_agent.bag.report:main",
            "bag_play = sar_agent.bag.play:main",
        ]
    },
)
