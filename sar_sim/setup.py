from setuptools import setup

PACKAGE = "sar_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    package_data={PACKAGE: ["data/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["config/sim.yaml"]),
        (f"share/{PACKAGE}/urdf", [f"{PACKAGE}/data/epuck.urdf"]),
    ],
    install_requires=["setuptools", "numpy", "pybullet"],
    python_requires=">=3.10",
    zip_safe=False,
    description="PyBullet e-puck simulator node for sar",
    license="Apache-2.0",
    entry_points={"console_scripts": ["sim_node = sar_sim.sim_node:main"]},
)
