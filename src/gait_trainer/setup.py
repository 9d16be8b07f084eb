"""ament_python package gait_trainer; also installs with plain pip."""
from setuptools import setup

PACKAGE = "gait_trainer"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools", "numpy"],
    zip_safe=True,
    maintainer="climber maintainers",
    maintainer_email="climber@example.org",
    description="GA and Q-learning runs, in-process experiments, the trainer node, launcher, recorder and replay.",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
