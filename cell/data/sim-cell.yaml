# The all-simulated cell: every device's twin runs as its own process on 127.0.0.1 and the real
# drivers talk to it over the real wire (Modbus TCP, serial over socket://). `cell demo` uses this.
cell:
  name: sim-cell
  scan_period_s: 0.05
  heartbeat_period_s: 0.5
  result_ack_timeout_s: 10
  cycle_timeout_s: 120
  plc_heartbeat_timeout_s: 3

recipes_dir: recipes

devices:
  plc:
    backend: modbus
    host: 127.0.0.1
    port: 0            # 0: use the address the spawned twin prints
    timeout_s: 1.0
    twin: {spawn: true}
  screen:
    backend: serial
    url: ""            # empty: use the socket:// URL the spawned twin prints
    timeout_s: 1.0
    twin: {spawn: true}
  camera:
    backend: none      # the camera twin comes with its own issue
  robot:
    backend: none      # the robot twin comes with its own issue
