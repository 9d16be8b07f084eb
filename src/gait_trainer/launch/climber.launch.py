"""``ros2 launch gait_trainer climber.launch.py legs:=6 algo:=q``: the training graph.

Every launch argument is a flag of ``python -m gait_trainer.launch`` (the run's options, the
launch options, recording and checkpoints; ``params_file:=FILE`` too), and the processes are the
launcher's own plan (:func:`gait_trainer.launch.node_specs_for`), so the two cannot drift: the
same nodes, names, namespaces and parameters. docs/configuration.md has the details.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node

from gait_trainer.launch import launch_arguments, node_specs_for


def _nodes(context, *args, **kwargs):
    given = {name: context.launch_configurations[name] for name, _ in launch_arguments()
             if context.launch_configurations.get(name, "") != ""}
    files = [given["params_file"]] if given.get("params_file") else []
    return [Node(package=s.package, executable=s.executable, namespace=s.namespace,
                 name=s.node_name, parameters=[*files, s.params], output="screen")
            for s in node_specs_for(given)]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value="", description=text)
         for name, text in launch_arguments()] + [OpaqueFunction(function=_nodes)])
