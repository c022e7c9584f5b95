# Dissertation chapter 6 on the simulator: a policy on the raw USBL fix learns, by model-based policy gradient with
# a heteroscedastic GP transition model, to reach a goal 113 m from the beacon (fix noise std ~3.6 m there, eq. 6.11)
# from starts ~30 m short of it, in 60 one-second ticks. Each batch: 4 trajectories, then the model and policy update
# in a separate process. `learn: false` with `load:` flies a saved policy without exploration or updates.
name: hetero_goal
safety:
  geofence: {radius: 150}
  max_depth: 20
  max_duration: 6000
  link_loss: {action: abort, timeout: 20}
finish: surface
tasks:
  - kind: learn_hetero_pg
    start: [60, 58]
    goal: [82, 78]
    depth: 5
    batches: 3
    trajectories: 4
    ticks: 60
    seed: 0
    samples: 16
    learn: true
    save: hetero_goal_policy.npz   # under the log directory (logs/)
