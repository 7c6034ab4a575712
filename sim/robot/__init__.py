"""The robot twin: a MuJoCo UR5e behind a UR controller emulator that the real ur-rtde client
drives (``cell twin robot``), and :class:`~sim.robot.inprocess.SimRobot`, the same model without a
wire. Modules import MuJoCo lazily, so :mod:`cell.geometry.layout`, :mod:`cell.geometry.kinematics` and
:mod:`cell.geometry.viewpoints` stay cheap for planners. See docs/robot-twin.md."""
