from setuptools import setup

PACKAGE = "sar_msgs_py"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools", "numpy", "pillow"],
    python_requires=">=3.10",
    zip_safe=False,
    description="Interface contract of the sar node graph",
    license="Apache-2.0",
)
