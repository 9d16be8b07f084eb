"""ament_python package climber_sim; also installs with plain pip."""
from setuptools import find_packages, setup

PACKAGE = "climber_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", ["config/modbus_map.yaml"]),
    ],
    install_requires=["setuptools", "numpy"],
    # climber_sim.envs (the PettingZoo / Gymnasium wrappers) also needs leg_agent
    extras_require={"envs": ["pettingzoo", "gymnasium"]},
    zip_safe=True,
    maintainer="climber maintainers",
    maintainer_email="climber@example.org",
    description="Pure numpy model of the pneumatic wall-climbing robot, and its simulator node.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["sim_node = climber_sim.sim_node:script"],
                  # Gymnasium's env plugin hook (read by Gymnasium 0.26-0.29; 1.x registers on
                  # ``import climber_sim.envs``, see climber_sim.envs.registration)
                  "gymnasium.envs": ["climber = climber_sim.envs.registration:register_envs"]},
)
