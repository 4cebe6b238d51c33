"""knead-camera: a depth camera (RealSense, a recording, or a synthetic one) → the
world-frame points of the dough on `knead/camera/points`.

Modules, one concept each: cli (arguments), scene (what the scene file says about the
camera and the workspace), extrinsics (the camera → world file), bus (iceoryx2, opened as
the Rust bus opens it), sources/ (where depth frames come from), softdevice (the
librealsense software device the synthetic sources inject into), render (synthetic depth
images), pipeline (depth → points, crop, table, EE, decimation), plane (the table fit),
clock (device time → CLOCK_MONOTONIC, scene time), states (the robot/state history),
stats (the exit figures), service (the loop)."""
