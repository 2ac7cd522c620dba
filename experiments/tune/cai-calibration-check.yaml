# Re-check of the calibration study's three best points (trials 0, 7, 6 of study cai-calibration)
# on seeds 1 and 2 (profile calibration-check), no pruning: is the ranking seed noise?
#   caiman tune calibrate-cai --profile calibration-check --space experiments/tune/cai-calibration-check.yaml \
#       --study cai-calibration-check --trials 3 --workers 2
pruner: none
sampler_seed: 0
enqueue:
- method.sigma: 0.5
  method.alpha1: 0.00012
  method.alpha2: 1.5e-06
  method.w2b: 40.0
  method.eps_p: 0.75
- method.sigma: 0.3076
  method.alpha1: 0.0003665
  method.alpha2: 9.129e-07
  method.w2b: 22.76
  method.eps_p: 0.8974
- method.sigma: 0.4702
  method.alpha1: 0.0001046
  method.alpha2: 2.696e-07
  method.w2b: 78.76
  method.eps_p: 0.6081
params:
  method.sigma:
    type: log_float
    low: 0.2
    high: 1.6
  method.alpha1:
    type: log_float
    low: 1.2e-05
    high: 0.0012
  method.alpha2:
    type: log_float
    low: 1.5e-07
    high: 1.5e-05
  method.w2b:
    type: float
    low: 10.0
    high: 80.0
  method.eps_p:
    type: float
    low: 0.6
    high: 1.0
