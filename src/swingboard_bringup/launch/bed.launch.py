"""The whole bed with the upstream launch tool: ``ros2 launch swingboard_bringup bed.launch.py``.

Starts the same nodes with the same parameter files and options as ``swingboard-session`` (both
take them from :func:`swingboard_bringup.bed.bed_nodes`): every node its own process with
``config/<node>.yaml``, then the extra params files, then ``-p`` assignments. Then, as the session
does, configures and activates the driver (``activate_driver:=false`` leaves it unconfigured).
The therapy session itself is started by the therapist (``/swingboard/session/start``).

Arguments (all optional; lists ';'-separated)::

    profile:=head|arm  cycles:=2  backend:=plant|sim_can|socketcan
    params_file:='a.yaml;b.yaml'  set:='trajectory_generator:board_speed_deg_s:=4.0;controller:mode:=ff_pid'
    config_dir:=<dir>  runs_dir:=<dir>  session_id:=<name>  live_view:=false  activate_driver:=true

Example: ``ros2 launch swingboard_bringup bed.launch.py profile:=arm backend:=sim_can``
(from the repository, or with SWINGBOARD_ROOT set, so ``config/`` is found). One bed per ROS
domain: launch it with its own ``ROS_DOMAIN_ID``.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition
from swingboard_bringup import bed
from swingboard_common import names


def _bed(context, *args, **kwargs):
    values = {name: LaunchConfiguration(name).perform(context) for name in bed.LAUNCH_ARGUMENTS}
    actions = []
    for launch in bed.launch_nodes(values):
        options = dict(package=launch.package, executable=launch.name, name=launch.name, namespace="",
                       output="screen", ros_arguments=launch.ros_arguments())
        if launch.name != names.DRIVER:
            actions.append(Node(**options))
            continue
        driver = LifecycleNode(**options)
        actions.append(driver)
        if bed.activate_driver(values):
            actions.append(RegisterEventHandler(OnStateTransition(
                target_lifecycle_node=driver, goal_state="inactive",
                entities=[EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(driver),
                                                      transition_id=Transition.TRANSITION_ACTIVATE))])))
            actions.append(EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(driver),
                                                       transition_id=Transition.TRANSITION_CONFIGURE)))
    return actions


def generate_launch_description():
    arguments = [DeclareLaunchArgument(name, default_value=default, description=description)
                 for name, (default, description) in bed.LAUNCH_ARGUMENTS.items()]
    return LaunchDescription(arguments + [OpaqueFunction(function=_bed)])
