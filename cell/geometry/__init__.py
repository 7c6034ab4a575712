"""The cell's geometry as plain numpy: layout (part, fixture, tool, home), UR5e kinematics,
capture viewpoints and frames. Product code: the planner and the engine use it at run time; the
robot and camera twins import it, never the reverse."""
