"""The robot twin: a MuJoCo UR5e behind a UR controller emulator that the real ur-rtde client
drives (``cell twin robot``), and :class:`~sim.robot.inprocess.SimRobot`, the same model without a
wire. Modules import MuJoCo lazily, so :mod:`sim.robot.layout`, :mod:`sim.robot.kinematics` and
:mod:`sim.robot.viewpoints` stay cheap for planners. See docs/robot-twin.md."""
