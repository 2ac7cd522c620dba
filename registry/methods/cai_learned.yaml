# Ablation: CAI from a fully learned dynamics MLP (no prior). Same CAI settings as caiman.yaml.
description: CAI from a fully learned dynamics model, no prior (ablation).
label: CAI-learned
bonus: cai
dynamics: learned
K: 64
action_deviation: [0.3, 0.3, 0.4]
sigma: 0.5         # CAI values calibrated with CAIMAN: see caiman.yaml (study cai-calibration)
eps_p: 0.75
w1: null
w2b: 40.0
w3: -5.0e-3
alpha1: 12.0e-5
alpha2: 1.5e-6
noise_beta: 0.5
