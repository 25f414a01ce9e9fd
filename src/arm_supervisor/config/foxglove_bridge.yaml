# The live view (arm_supervisor foxglove_bridge; `graph --foxglove`): the Foxglove WebSocket
# server. Loopback only; port 0 = any free port (printed as `foxglove: serving ws://localhost:PORT`).
foxglove_bridge:
  ros__parameters:
    host: 127.0.0.1
    port: 8765
