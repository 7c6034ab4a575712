# A real cell: copy this file, fill in your addresses, then commission it with
#   cell run --config my-cell.yaml --check
# which connects to every device, reads its identity and state, moves nothing, and prints one
# line per device (exit 0 when all four answer). No twin is spawned: every device is hardware
# (or a twin you started by hand with `cell twin NAME`, which speaks the same wire).
cell:
  name: line-3-cell
  scan_period_s: 0.05
  heartbeat_period_s: 0.5
  result_ack_timeout_s: 10
  cycle_timeout_s: 120
  plc_heartbeat_timeout_s: 3

recipes: [recipes/emblem-interlaced-xy.yaml]
data_dir: /var/lib/inspection-cell   # results store and golden sets

lights:                      # the pattern source the screen driver drives (cell.lighting)
  - name: projector
    kind: projector
    resolution_px: [1920, 1080]
    throw: 1.875             # distance / image width
    body_mm: [60, 40, 80]    # its housing on the tool, for the robot's collision model
    mount: {at: tool, offset_mm: [60, 0, 0], aim_mm: 300}   # camera frame, mm

devices:
  plc:
    backend: modbus          # Modbus TCP server of the line PLC (docs/plc-register-map.md)
    host: 192.0.2.10
    port: 502
    timeout_s: 1.0
  screen:
    backend: serial          # the pattern screen's serial port (docs/protocols/pattern-screen.md)
    url: /dev/ttyUSB0        # or socket://HOST:PORT, rfc2217://HOST:PORT
    timeout_s: 1.0
  robot:
    backend: ur-rtde         # a UR e-Series controller in remote control (RTDE 30004)
    host: 192.0.2.20
    timeout_s: 10.0
  camera:
    backend: opencv          # a network camera OpenCV opens (MJPEG/RTSP URL) or a device index
    url: http://192.0.2.30:8081/stream
    settings_url: http://192.0.2.30:8081/settings
    width_px: 2448
    height_px: 2048
    focal_px: 4500
