# The all-simulated cell with a pattern screen seen in reflection instead of the projector (issue
# 16; the layout chosen by `cell design`, docs/decisions/0008-emblem-cell-layout.md): a 13.3 inch
# LCD (1920 x 1080, 0.153 mm pitch: 294 x 165 mm) carried on the tool as a deflectometry head
# (recipes/layouts/tool-screen-200.yaml), its face in the camera's image plane and square to the
# optical axis, the camera looking through a hole in it, 200 mm from the part (its recipe's
# standoff; a lens of 3000 px focal length keeps 15 px/mm); the camera twin renders its reflection
# (sim.screen_reflection, docs/camera-twin.md). Otherwise as sim-cell.yaml:
# the PLC, the screen and the robot twins run as their own processes on
# loopback and the real drivers talk to them over the real wire (Modbus TCP, serial over
# socket://, ur-rtde's RTDE/script/dashboard ports); the camera twin renders in this process
# from the robot's actual pose under the screen's actual framebuffer, seeing whatever part the
# PLC twin has at its station. `cell run --config cell/data/sim-cell.yaml --start` inspects.
cell:
  name: sim-cell-screen
  scan_period_s: 0.05
  heartbeat_period_s: 0.5
  result_ack_timeout_s: 30
  cycle_timeout_s: 600
  plc_heartbeat_timeout_s: 3

# The recipes this cell runs (the PLC asks for one by its id).
recipes: [recipes/emblem-screen.yaml]
# Results store and golden sets (override with --data DIR).
data_dir: runs/sim-cell-screen

# The light: the LCD on the tool (tilt 0: facing where the camera looks, its image readable from
# the part); the pattern screen's twin is its firmware (its resolution), the robot's collision
# model carries its housing (cell.lighting; docs/decisions/0007-lighting-in-the-config.md).
# The recipes' pattern regions are then sizes on the screen's face (px_per_mm = 1 / pitch).
lights:
  - name: lcd
    kind: screen
    resolution_px: [1920, 1080]
    pixel_pitch_mm: 0.153
    body_mm: [300, 170, 20]  # the panel and its frame (collisions)
    mount: {at: tool, offset_mm: [0, 0, 0], tilt_deg: [0, 0, 0]}

devices:
  plc:
    backend: modbus
    host: 127.0.0.1
    port: 0            # 0: use the address the spawned twin prints
    timeout_s: 1.0
    twin: {spawn: true, args: [--recipe-id, "14016", --index-s, "1.0"]}
  screen:
    backend: serial
    url: ""            # empty: use the socket:// URL the spawned twin prints
    timeout_s: 1.0
    twin: {spawn: true, args: [--no-pty]}
  robot:
    backend: ur-rtde
    host: 127.0.0.61   # ur-rtde's ports are fixed: the twin serves them on its own address
    twin: {spawn: true, args: [--speed, "8"]}
  camera:
    backend: sim       # the camera twin in this process (lossless frames)
    width_px: 2448
    height_px: 2048
    focal_px: 3000     # 15 px/mm at the head's 200 mm working distance (tool-screen-200)
    engine: gl
    quality: draft
    seed: 1
    jitter_mm: 0.05    # the fixture's placement tolerance (1 sigma)
    jitter_deg: 0.05
