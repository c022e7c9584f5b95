# The demo: dive, go to two points, fly a survey square, surface (`murk run demo` flies it on the embedded
# simulator; `make run` flies rings).
name: demo
safety:
  geofence: {radius: 120}
  max_depth: 20
  max_duration: 900
  link_loss: {action: continue, timeout: 30}
estimator:
  usbl_model: eq6_11
  converged_std: 3.0
finish: surface
params: {WPNAV_SPEED: 50}   # survey speed, cm/s (ArduSub SITL boots with 100; a vehicle's own may exceed a BlueROV2's top speed)
tasks:
  - {kind: goto, n: 0, e: 0, depth: 3, tolerance: 1.0, timeout: 60}
  - {kind: goto, n: 15, e: 5, depth: 3, tolerance: 1.0, timeout: 120}
  - {kind: goto, n: 10, e: -10, depth: 4, tolerance: 1.0, timeout: 120}
  - kind: survey
    waypoints: [[10, 0], [20, 0], [20, 10], [10, 10]]
    depth: 4
    tolerance: 1.0
    via: guided
  - {kind: surface}
