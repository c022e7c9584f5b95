# A QGroundControl plan flown as QGroundControl and ArduSub mean it (docs/missions.md, "QGroundControl plans"):
# lake_survey.plan has waypoints in frame 0 (altitude AMSL against its home at the surface, 372 m) and frame 3
# (relative to home), each at its own depth, two DO_CHANGE_SPEED items and a NAV_LOITER_TIME of 15 s. Without
# --connect the embedded simulator starts at the plan's home; `via: auto` flies the same items as one AUTO mission.
name: lake_survey
safety:
  geofence: {radius: 40}
  max_depth: 10
  max_duration: 900
  link_loss: {action: abort, timeout: 20}
finish: surface
tasks:
  - {kind: survey, plan: lake_survey.plan, via: guided, tolerance: 1.0}
  - {kind: surface}
