# Baseline: random network distillation on the full state (Burda et al.), weight w4 = 10 (Table II).
description: RND bonus on the full state.
label: RND-full
bonus: rnd
rnd_state: full
w1: null
w3: -5.0e-3
w4: 10.0
noise_beta: 0.5
