# Dissertation 5.5.4 on the simulator: SPGP-Sarsa learns to drive from the start ring to the goal ring at 1 Hz.
# `make run` flies it, then flies the greedy policy from 20 perturbed starts (`evaluate`: "reached k of n") and saves
# the learner; `learn: false` with `load:` flies a saved learner greedily.
# `fit: true` refits the hyperparameters and pseudo inputs in a separate process after each episode
# (docs/results/vehicle.md: over five learning seeds it reaches the goal ring from 85 of 100 perturbed starts on an
# Intel Xeon, 46 of 100 on an AMD EPYC; `fit: false` from 26 on the Xeon).
name: rings
safety:
  geofence: {radius: 60}
  max_depth: 10
  max_duration: 4000
  link_loss: {action: abort, timeout: 20}
finish: surface
tasks:
  - kind: learn_spgp
    start: [0, 0]
    goal: [8, 0]
    ring_radius: 2.5
    depth: 2
    episodes: 20
    max_steps: 20
    pseudo_inputs: 30
    epsilon: 0.1
    heading_jitter_deg: 25
    seed: 0
    learn: true
    fit: true              # under the prior fit_prior_weight (default 1) centred on the initial guess
    evaluate: 20           # greedy episodes after learning, from the perturbed starts of evaluation_seed
    evaluation_seed: 123
    save: rings_spgp.npz   # under the log directory (logs/)
