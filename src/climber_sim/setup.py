"""ament_python package climber_sim; also installs with plain pip."""
from setuptools import setup

PACKAGE = "climber_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", ["config/modbus_map.yaml"]),
    ],
    install_requires=["setuptools", "numpy"],
    zip_safe=True,
    maintainer="climber maintainers",
    maintainer_email="climber@example.org",
    description="Pure numpy model of the pneumatic wall-climbing robot, and its simulator node.",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
