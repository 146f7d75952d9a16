"""Stage deploy: the robot-PC bundle of an ONNX policy, gated by a sim-to-sim run over the robot's own wire.

``artifacts/deploy/``: ``policy.onnx`` (batch 1, metadata inside), ``bundle.yaml`` (everything the robot
side needs, in policy order with SDK motor indices), ``sim2sim.json`` (the gate's verdict), ``README.md``
(the robot-PC commands) and ``manifest.json`` (SHA-256 of every file). ``runtime/`` is what runs it on the
robot PC (torch-free); ``sim_bridge.py`` is the MuJoCo "robot" of the gate. See README.md beside this file.
"""
