"""CAI under a CAIMAN run's learned model against its kinematic prior alone, on the same states.

Why: on single_wall CAIMAN (prior + learned residual) learns on fewer seeds than CAI-kinematic (the
prior alone), with every CAI setting shared, and its training CAI is about half as large. This
measures, without training, how the residual a run learned changes the bonus it pays: for each run,
states are visited by two policies, and on every state the CAI of both models is taken with the
same K sampled commands (two estimators seeded alike), so a difference is the models' alone:
- scripted: the scripted pusher (caiman.sim.scripted), method-agnostic states along a solution
  round the task's walls (domain randomisation on, as in training);
- own: the run's final HL policy (the states its training converged to).

Per run and policy it reports the share of steps in contact, each model's one-step error on the
object's displacement in contact (m, against the simulated transition, as the model is trained:
state and achieved velocity to the object's move), the mean r_CAI in and out of contact
under each model, their ratio in contact, the share of contact steps where the run's model gives
less than the prior, and the bonus the reward pays per HL step (dt * w2(r) * r, the `reward/cai`
metric's units) under each. Unstable env-steps are left out.

    MLFLOW_TRACKING_URI=sqlite:////work/rerun/mlflow.db .venv/bin/python \\
        experiments/diagnosis/cai_residual.py paper-fig4 c4406a081b31 ... [--envs 64 --episodes 1]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import torch

from caiman.learn.dynamics import DynamicsModel
from caiman.learn.influence import CAIEstimator, adaptive_weight
from caiman.report.trace import run_artifacts
from caiman.sim.env import PushEnv
from caiman.sim.layout import STATE
from caiman.sim.scripted import ScriptedPusher
from caiman.spec import RunSpec
from caiman.track.query import experiment_runs


def rollout(
    spec: RunSpec, act, models: dict[str, DynamicsModel], envs: int, episodes: int, seed: int
) -> dict:
    """Run `act` for `episodes` episodes of every env; r_CAI of each reached state under each model."""
    m = spec.method
    estimators = {
        name: CAIEstimator(model, K=m.K, deviation=m.action_deviation, sigma=m.sigma, seed=seed)
        for name, model in models.items()
    }
    env = PushEnv(spec.task, envs, seed)
    values: dict[str, list[np.ndarray]] = {name: [] for name in models}
    errors: dict[str, list[np.ndarray]] = {name: [] for name in models}
    moved: list[np.ndarray] = []
    contact: list[np.ndarray] = []
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(episodes * spec.task.episode_steps):
            before = obs["state"]
            obs, _, _, extras = env.step(act(obs))
            keep = ~extras["unstable"].bool()
            state = extras["next_state"][keep]
            # the transition the models are trained on: (state, achieved velocity) -> object displacement
            true = state[:, STATE.object_xy] - before[keep][:, STATE.object_xy]
            for name, model in models.items():
                values[name].append(estimators[name](state).numpy())
                pred = model.displacement(before[keep], extras["achieved_velocity"][keep])
                errors[name].append((pred - true).norm(dim=-1).numpy())
            moved.append(true.norm(dim=-1).numpy())
            contact.append(extras["contact"][keep].numpy().astype(bool))
    r = {name: np.concatenate(v) for name, v in values.items()}
    err = {name: np.concatenate(v) for name, v in errors.items()}
    touch = np.concatenate(contact)
    dt = spec.task.hl_dt

    def bonus(x: np.ndarray) -> float:
        t = torch.from_numpy(x)
        return float((dt * adaptive_weight(t, m.w2b, m.alpha1, m.alpha2) * t).mean())

    out: dict = {"steps": int(touch.size), "contact_share": float(touch.mean())}
    if touch.any():
        out["object_step_in_contact_m"] = float(np.concatenate(moved)[touch].mean())
    for name, x in r.items():
        out[name] = {
            "one_step_error_in_contact_m": float(err[name][touch].mean()) if touch.any() else None,
            "cai_in_contact": float(x[touch].mean()) if touch.any() else None,
            "cai_out_of_contact": float(x[~touch].mean()) if (~touch).any() else None,
            "bonus_per_step": bonus(x),
            "bonus_per_contact_step": bonus(x[touch]) if touch.any() else None,
        }
    if touch.any():
        learned, prior = r["run"][touch], r["prior"][touch]
        out["ratio_in_contact"] = float(learned.mean() / prior.mean()) if prior.mean() > 0 else None
        out["share_of_contact_steps_below_prior"] = float((learned < prior).mean())
    return out


def measure(experiment: str, run_hash: str, envs: int, episodes: int, seed: int) -> dict:
    runs = experiment_runs(experiment)
    found = runs[(runs.hash == run_hash) & (runs.status == "FINISHED")]
    if found.empty:
        raise SystemExit(f"error: no FINISHED run {run_hash} in experiment {experiment!r}")
    with tempfile.TemporaryDirectory() as tmp:
        spec, policy, model = run_artifacts(str(found.iloc[0].run_id), tmp)
    if spec.task.robot != "planar":
        raise SystemExit(f"error: run {run_hash}: the planar robot only, not {spec.task.robot!r}")
    prior = DynamicsModel("kinematic", dt=model.dt, eps_p=model.eps_p)
    models = {"run": model, "prior": prior}
    pusher = ScriptedPusher(spec.task)
    return {
        "experiment": experiment,
        "hash": run_hash,
        "task": spec.task.name,
        "method": spec.method.name,
        "dynamics": spec.method.dynamics,
        "seed": spec.seed,
        "scripted": rollout(spec, pusher, models, envs, episodes, seed),
        "own": rollout(spec, lambda obs: policy(obs["policy"]), models, envs, episodes, seed),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment")
    parser.add_argument("hashes", nargs="+")
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = [measure(args.experiment, h, args.envs, args.episodes, args.seed) for h in args.hashes]
    text = json.dumps(results, indent=1)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
