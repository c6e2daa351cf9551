"""What the tests share (no test module imports another):

- stack: the stack's processes on free ports (fcu, sim-bridge, gcs), process and port helpers,
  and what a flight leaves (onboard log rows, exit lines);
- bridge: the plant bridge driven from the firmware's side (BridgeProc, FakeFirmware);
- params: PARAM_* messages and their decoding (the parameter protocol);
- missions: mission items (the square, missions with awkward values, the test firmware's check);
- signing: the signing tests' parameter, key files and leak forms;
- scenarios: scenario files with one bad field;
- garbage: hostile datagrams made from a valid frame;
- flood: the UDP flooder, run as its own process (``python -m tests.harness.flood``).
"""
