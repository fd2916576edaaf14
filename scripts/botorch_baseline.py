#!/usr/bin/env python3
"""BoTorch's preference learning on an ibps pool, in ibps's protocol, for docs/peers.md.

    .venv-peers/bin/python scripts/botorch_baseline.py --pool benchmarks/pools/lunarlander.json \\
        --utility benchmarks/pools/lunarlander-utility.json --beta 2 --kernel linear --acqf eubo \\
        --runs 21 --interactions 100 --out results/botorch-lunarlander-linear-eubo.jsonl --no-timing

(the environment: scripts/setup-botorch.sh). The learner is BoTorch's PairwiseGP (Chu and
Ghahramani's probit preference GP, Laplace approximation, hyperparameters fitted by
fit_gpytorch_mll after every answer) with either a linear kernel, ScaleKernel(LinearKernel()) on
the same 4 features ibps sees (the model class of ibps's linear utility), or PairwiseGP's default
kernel (a scaled RBF kernel with its priors). The protocol is ibps's pool protocol: the first
candidate is drawn uniformly; each query pairs one candidate with the best so far (the last
winner); the acquisition function picks the candidate, over the whole pool, that maximises
EUBO (AnalyticExpectedUtilityOfBestOption, the expected maximum of the two utilities under the
posterior: the paper's noiseless EUS) or qEUBO (its Monte Carlo form, 256 quasi-random samples);
the teacher is the softmax (Boltzmann-rational) teacher of ibps's `rational` kind,
P(better) = 1 / (1 + exp(-beta <w*, u_new - u_best>)) with w* unit-normalised.

After every answer a row is written with ibps's field names: `true_utility` is <w*, u> of the
candidate with the largest posterior mean (the learner's answer), `optimal_true_utility` the
pool's best, `alignment` the cosine between w* and the least-squares linear fit of the posterior
mean over the pool (for the linear kernel, the posterior mean's own direction), `select_ms` and
`update_ms` the wall times of choosing the candidate and of refitting the model (0 with
--no-timing), `fit_failed` whether fit_gpytorch_mll gave up (BoTorch's ModelFittingError; the
linear kernel's Gram matrix has rank 4, and its fits sometimes fail), in which case the last
fitted hyperparameters are kept and the Laplace approximation is recomputed on the new data.
Rerunning the same command resumes: the complete runs of an output with the same header are kept.
Unlike ibps's sweeps, reruns are not byte-identical: numpy's least squares and BoTorch's fit
differ in the last digits from one process to the next, and such differences occasionally
change which of two near-tied candidates is the answer. What is shared with ibps's runs: the pool, w*, the teacher's model and beta, the
protocol, the number of runs and queries. What is not: the random numbers (numpy's generator
seeded by (seed, run) draws the first candidate and the answers; ibps uses its own streams), so
runs are not paired with ibps's and comparisons use unpaired intervals.
"""

import argparse
import json
import math
import os
import time
import warnings

# One BLAS thread: fewer sources of run-to-run variation. The runs are still not bit-for-bit
# reproducible (docs/peers.md): alignment differs in its last digits between reruns, and the fit
# can then pick another of two near-tied answers.
for _var in ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"]:
    os.environ[_var] = "1"

import numpy as np  # noqa: E402
import torch  # noqa: E402

# Imports after torch so that the threads are set first.
torch.set_num_threads(1)
torch.set_default_dtype(torch.float64)

from botorch import fit_gpytorch_mll  # noqa: E402
from botorch.exceptions.errors import ModelFittingError  # noqa: E402
from botorch.acquisition.preference import (  # noqa: E402
    AnalyticExpectedUtilityOfBestOption,
    qExpectedUtilityOfBestOption,
)
from botorch.models.pairwise_gp import (  # noqa: E402
    PairwiseGP,
    PairwiseLaplaceMarginalLogLikelihood,
)
from botorch.sampling import SobolQMCNormalSampler  # noqa: E402
from gpytorch.kernels import LinearKernel, ScaleKernel  # noqa: E402

FORMAT = "botorch-baseline/1"


def load(pool_path, utility_path):
    with open(pool_path) as f:
        pool = json.load(f)
    with open(utility_path) as f:
        w = np.array(json.load(f)["weights"], dtype=float)
    x = np.array(pool["features"], dtype=float)
    return x, w / np.linalg.norm(w)


def make_model(points, comparisons, kernel):
    kw = {"covar_module": ScaleKernel(LinearKernel())} if kernel == "linear" else {}
    return PairwiseGP(points, comparisons, **kw)


def run_one(x, w, beta, kernel, acqf, interactions, seed, run, timing):
    rng = np.random.default_rng([seed, run])
    torch.manual_seed(seed * 1_000_003 + run)
    xt = torch.tensor(x)
    n = len(x)
    utilities = x @ w
    shown = [int(rng.integers(n))]  # candidate indices; datapoints are their features
    comparisons = []  # (winner, loser) as positions in `shown`
    best = 0  # position in `shown` of the best so far
    model = None
    rows = []
    for t in range(1, interactions + 1):
        clock = time.perf_counter()
        if model is None:
            c = int(rng.integers(n - 1))
            c = c + 1 if c >= shown[best] else c
        else:
            if acqf == "eubo":
                f = AnalyticExpectedUtilityOfBestOption(pref_model=model)
            else:
                f = qExpectedUtilityOfBestOption(
                    pref_model=model, sampler=SobolQMCNormalSampler(torch.Size([256]), seed=t)
                )
            pairs = torch.stack([xt, xt[shown[best]].expand(n, -1)], dim=1)
            with torch.no_grad():
                scores = torch.cat([f(pairs[i : i + 500]) for i in range(0, n, 500)])
            scores[shown[best]] = -math.inf
            c = int(torch.argmax(scores))
        select_ms = (time.perf_counter() - clock) * 1e3
        z = utilities[c] - utilities[shown[best]]
        better = rng.random() < 1 / (1 + math.exp(-beta * z))
        clock = time.perf_counter()
        shown.append(c)
        new = len(shown) - 1
        comparisons.append((new, best) if better else (best, new))
        error = (z > 0 and not better) or (z < 0 and better)
        if better:
            best = new
        points = xt[shown]
        comp = torch.tensor(comparisons, dtype=torch.long)
        previous = model
        model = make_model(points, comp, kernel)
        fit_failed = False
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
            except ModelFittingError:
                # Keep the last fitted hyperparameters (or the priors' defaults) and recompute
                # the Laplace approximation on the new data.
                fit_failed = True
                model = make_model(points, comp, kernel)
                if previous is not None:
                    model.covar_module.load_state_dict(previous.covar_module.state_dict())
                    model.set_train_data(points, comp, update_model=True)
        update_ms = (time.perf_counter() - clock) * 1e3
        with torch.no_grad():
            mean = model.posterior(xt).mean.squeeze(-1).numpy()
        answer = int(np.argmax(mean))
        design = np.hstack([x, np.ones((n, 1))])
        coef = np.linalg.lstsq(design, mean, rcond=None)[0][:-1]
        norm = np.linalg.norm(coef)
        rows.append(
            {
                "run": run,
                "interaction": t,
                "true_utility": float(utilities[answer]),
                "optimal_true_utility": float(utilities.max()),
                "expert_error": bool(error),
                "verdict": "better" if better else "worse",
                "alignment": float(coef @ w / norm) if norm > 0 else 0.0,
                "fit_failed": fit_failed,
                "select_ms": select_ms if timing else 0.0,
                "update_ms": update_ms if timing else 0.0,
            }
        )
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pool", required=True)
    ap.add_argument("--utility", required=True)
    ap.add_argument("--beta", type=float, required=True)
    ap.add_argument("--kernel", choices=["linear", "default"], default="linear")
    ap.add_argument("--acqf", choices=["eubo", "qeubo"], default="eubo")
    ap.add_argument("--runs", type=int, default=21)
    ap.add_argument("--interactions", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--label", default=None)
    ap.add_argument("--out", required=True)
    ap.add_argument("--no-timing", action="store_true")
    args = ap.parse_args()
    x, w = load(args.pool, args.utility)
    label = args.label or f"botorch {args.kernel} {args.acqf}"
    import botorch
    import gpytorch

    header = {
        "format": FORMAT,
        "label": label,
        "pool": args.pool,
        "utility": args.utility,
        "teacher": {"kind": "rational", "beta": args.beta},
        "kernel": args.kernel,
        "acqf": args.acqf,
        "seed": args.seed,
        "runs": args.runs,
        "interactions": args.interactions,
        "timing": not args.no_timing,
        "random_true_utility": float((x @ w).mean()),
        "versions": {
            "botorch": botorch.__version__,
            "gpytorch": gpytorch.__version__,
            "torch": torch.__version__,
            "numpy": np.__version__,
        },
    }
    done, kept = set(), []
    if os.path.exists(args.out):
        with open(args.out) as f:
            lines = f.read().split("\n")
        if lines and lines[0] == json.dumps({"header": header}):
            rows = [json.loads(line) for line in lines[1:] if line.strip()]
            per_run = {}
            for r in rows:
                per_run.setdefault(r["run"], []).append(r)
            done = {k for k, v in per_run.items() if len(v) == args.interactions}
            kept = [json.dumps(r) for k in sorted(done) for r in per_run[k]]
    with open(args.out, "w") as f:
        f.write(json.dumps({"header": header}) + "\n")
        for line in kept:
            f.write(line + "\n")
        f.flush()
        for run in range(args.runs):
            if run in done:
                continue
            for row in run_one(
                x, w, args.beta, args.kernel, args.acqf, args.interactions, args.seed, run,
                not args.no_timing,
            ):
                f.write(json.dumps({"setting": label, **row}) + "\n")
            f.flush()


if __name__ == "__main__":
    main()
