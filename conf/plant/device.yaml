# A live plant behind a serial line (pyserial: /dev/ttyUSB0, socket://host:port, rfc2217://...)
# or an OPC UA server (asyncua), paced in real time (plants/device/plant.py; the protocol in
# plants/device/protocol.py). Limits are always on; every fault sends safe_input.
#   ddtune-emulate plant=dc_motor --serial socket://127.0.0.1:5555 &
#   python -m pipeline plant=device plant.url=socket://127.0.0.1:5555 plant.sample_time=0.01 'plant.input_limits=[0,5]'
_target_: plants.device.DevicePlant
url: null                 # socket://127.0.0.1:5555 | /dev/ttyUSB0 | rfc2217://host:port | opc.tcp://host:4840
sample_time: null         # the loop's period, s (a device that states its own must agree)
input_limits: null        # [lo, hi]: required, u is clipped to it
safe_input: 0.0           # applied on every fault, on Ctrl-C, and between runs
transport: serial         # serial | opcua
rate_limit: null          # largest |du/dt|, input units per second
output_limits: null       # [lo, hi]: an output outside aborts the run
watchdog_s: null          # longest wait for a reply, s (null: half a sample time)
max_deadline_misses: 0.01 # largest fraction of a run's samples applied after the next tick
max_late_in_row: 10       # misses in a row that abort the run
reset: command            # how each run starts: command (the device's RESET) | rest (rest_s at safe_input)
rest_s: 0.0
input_node: null          # OPC UA: the input node id, e.g. ns=2;s=u
output_node: null         # OPC UA: the output node id, e.g. ns=2;s=y
applied_node: null        # OPC UA: a node with the input the actuator applied (null: the value written is recorded)
baudrate: 115200          # of a real serial port
input_unit: ""
output_unit: ""
name: device
seed: ${seed}             # (not sent: a device's noise is its own)
