# Search space of the CAI calibration (issue 6): the parameters the paper set for Isaac Sim's scales.
#   caiman tune calibrate-cai --space experiments/tune/cai-calibration.yaml --study cai-calibration \
#       --trials 16 --workers 2
# Objective: mean normalised AUC of eval success over single_object (500 it) and single_wall (700 it).
# sigma and alpha1/alpha2 are partly redundant (r_CAI ~ 1/sigma^2, alpha are thresholds on r), so the
# ranges are wide and log-scaled; the first trial is the current registry values.
sampler_seed: 0
pruner: median
# Success at 100-300 iterations is noise (a first study pruned 10 of 12 trials at iteration 100):
# prune only after 400 iterations of single_object, against the median of 3 complete trials.
pruner_warmup_steps: 400
pruner_startup_trials: 3
enqueue:
  - method.sigma: 0.5
    method.alpha1: 1.2e-4
    method.alpha2: 1.5e-6
    method.w2b: 40.0
    method.eps_p: 0.75
params:
  method.sigma: {type: log_float, low: 0.2, high: 1.6}
  method.alpha1: {type: log_float, low: 1.2e-5, high: 1.2e-3}
  method.alpha2: {type: log_float, low: 1.5e-7, high: 1.5e-5}
  method.w2b: {type: float, low: 10.0, high: 80.0}
  method.eps_p: {type: float, low: 0.6, high: 1.0}
