# Baseline: random network distillation on the object state only, weight w4 = 10 (Table II).
description: RND bonus on the object state only.
label: RND-object
bonus: rnd
rnd_state: object
w1: null
w3: -5.0e-3
w4: 10.0
noise_beta: 0.5
