# The cell's backbone alone: the PLC and screen twins as their own processes on 127.0.0.1,
# through the real drivers (Modbus TCP, serial over socket://). With no camera and no robot the
# cell shows each recipe's patterns and answers INCOMPLETE (it never passes a part). `cell demo`
# uses this.
cell:
  name: backbone-cell
  scan_period_s: 0.05
  heartbeat_period_s: 0.5
  result_ack_timeout_s: 10
  cycle_timeout_s: 120
  plc_heartbeat_timeout_s: 3

recipes_dir: recipes
data_dir: runs/backbone-cell

devices:
  plc:
    backend: modbus
    host: 127.0.0.1
    port: 0
    timeout_s: 1.0
    twin: {spawn: true}
  screen:
    backend: serial
    url: ""
    timeout_s: 1.0
    twin: {spawn: true}
  camera:
    backend: none
  robot:
    backend: none
