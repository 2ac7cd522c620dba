# Baseline: distance heuristic r_heu = exp(-|p_r - p_o|), weight w5 = 0.01 (Table II), as in Jeon et al.
description: Dense robot-object distance heuristic.
label: Heuristics
bonus: heuristic
w1: null
w3: -5.0e-3
w5: 0.01
noise_beta: 0.5
