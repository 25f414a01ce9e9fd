"""DAQ bridge of the arm: simulated (MuJoCo / Table 2) and real (UE9, NI-DAQmx) backends with safety."""

import os

# MuJoCo without an OpenGL backend: the simulated plant never renders, and loading one (GLFW) was a
# large part of MuJoCo's import at every bridge start. Set before any module of the package imports
# MuJoCo; a MUJOCO_GL the user set is kept.
os.environ.setdefault("MUJOCO_GL", "disable")
