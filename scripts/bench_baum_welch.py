"""Speed of our Baum-Welch against hmmlearn's CategoricalHMM, measured in the same run.

The equivalent HMM: 3 hidden states and 3 symbols, the symbols being the 3 actions. Our learner
runs with one observation symbol and ``tied_transitions=True`` (transitions independent of the
action), which makes the FSC exactly that HMM; both start from the same random parameters and run
a fixed number of EM iterations (``tol=-inf``), so they do the same work, and the script checks that
they compute the same log-likelihoods. Data: sampled from a random 3-state HMM, 10^4 and 10^5 steps
in episodes of 3 and 100 steps (hmmlearn gets the concatenation with ``lengths``).

Columns: ``ours`` is the learner as shipped (identical episodes merged, which is exact),
``ours-nomerge`` the same code with merging off (the pure vectorised forward-backward), and
hmmlearn's ``scaling`` and ``log`` implementations. The ratio is hmmlearn's faster implementation
over ours. A last table times the general FSC (3 observations, action-dependent transitions), which
hmmlearn cannot express, for reference.

``--hmmlearn-iter N`` (default 100) lets hmmlearn run only N iterations, its time then scaled to 100
and marked ``*``: its cost per iteration is constant under ``tol=-inf``, and at 10^5 three-step
episodes its ``log`` implementation takes minutes per configuration.

    .venv/bin/python scripts/bench_baum_welch.py [--iter 100] [--hmmlearn-iter 100] [--quick]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from learning.baum_welch import BaumWelch
from learning.episodes import EpisodeSet


def sample_hmm_data(rng, steps: int, length: int, k: int = 3, n_sym: int = 3) -> EpisodeSet:
    start = rng.dirichlet(np.ones(k))
    trans = rng.dirichlet(np.ones(k), size=k)
    emis = rng.dirichlet(np.ones(n_sym), size=k)
    episodes = []
    for _ in range(steps // length):
        s = rng.choice(k, p=start)
        acts = np.empty(length, dtype=np.int64)
        for i in range(length):
            acts[i] = rng.choice(n_sym, p=emis[s])
            s = rng.choice(k, p=trans[s])
        episodes.append(np.stack([np.zeros(length, dtype=np.int64), acts], axis=1))
    return EpisodeSet(["o"], [f"a{i}" for i in range(n_sym)], episodes)


def time_ours(data, start, trans, emis, n_iter, merge: bool):
    n_act = emis.shape[1]
    eta = np.repeat(trans[:, None, None, :], n_act, axis=1)
    bw = BaumWelch(n_states=len(start), max_iter=n_iter, tol=-np.inf, smoothing=0.0, tied_transitions=True,
                   init=(start[None, :], emis, eta), merge_duplicates=merge)
    t = time.perf_counter()
    bw.fit(data)
    return time.perf_counter() - t, np.array(bw.history_)


def time_hmmlearn(data, start, trans, emis, n_iter, implementation):
    from hmmlearn.hmm import CategoricalHMM

    x = np.concatenate([e[:, 1] for e in data.episodes])[:, None]
    lengths = np.array([len(e) for e in data.episodes])
    model = CategoricalHMM(n_components=len(start), n_features=emis.shape[1], n_iter=n_iter,
                           tol=-np.inf, init_params="", params="ste", implementation=implementation)
    model.startprob_, model.transmat_, model.emissionprob_ = start.copy(), trans.copy(), emis.copy()
    t = time.perf_counter()
    model.fit(x, lengths)
    return time.perf_counter() - t, np.array(model.monitor_.history)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iter", type=int, default=100, help="EM iterations (default 100)")
    parser.add_argument("--hmmlearn-iter", type=int, default=None,
                        help="iterations hmmlearn actually runs, scaled to --iter (default: --iter)")
    parser.add_argument("--quick", action="store_true", help="10^4 steps only")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import hmmlearn

    n_iter = args.iter
    h_iter = min(args.hmmlearn_iter or n_iter, n_iter)
    scale = n_iter / h_iter
    mark = "*" if h_iter < n_iter else ""
    sizes = [10**4] if args.quick else [10**4, 10**5]
    print(f"Baum-Welch, 3 states, 3 symbols (actions), {n_iter} EM iterations; "
          f"numpy {np.__version__}, hmmlearn {hmmlearn.__version__}, python {platform.python_version()}")
    if mark:
        print(f"* hmmlearn ran {h_iter} iterations, its time scaled by {scale:g}")
    header = (f"{'steps':>7} {'len':>4} {'episodes':>8} {'distinct':>8} | {'ours':>8} {'nomerge':>8} | "
              f"{'scaling':>9} {'log':>9} | {'best/ours':>9} {'best/nomerge':>12} | {'max rel dLL':>11}")
    print(header)
    print("-" * len(header))
    rng = np.random.default_rng(args.seed)
    for length in (3, 100):
        for steps in sizes:
            data = sample_hmm_data(rng, steps, length)
            distinct = len(np.unique(np.stack(data.episodes).reshape(len(data.episodes), -1), axis=0))
            start = rng.dirichlet(np.ones(3))
            trans = rng.dirichlet(np.ones(3), size=3)
            emis = rng.dirichlet(np.ones(3), size=3)
            t_ours, h_ours = time_ours(data, start, trans, emis, n_iter, merge=True)
            t_plain, _ = time_ours(data, start, trans, emis, n_iter, merge=False)
            t_s, h_s = time_hmmlearn(data, start, trans, emis, h_iter, "scaling")
            t_l, _ = time_hmmlearn(data, start, trans, emis, h_iter, "log")
            t_s, t_l = t_s * scale, t_l * scale
            best = min(t_s, t_l)
            drel = float(np.max(np.abs(h_ours[:h_iter] - h_s) / np.abs(h_s)))
            print(f"{steps:>7} {length:>4} {len(data.episodes):>8} {distinct:>8} | {t_ours:>7.3f}s "
                  f"{t_plain:>7.3f}s | {t_s:>8.2f}s{mark or ' '}{t_l:>8.2f}s{mark or ' '}| "
                  f"{best / t_ours:>8.1f}x {best / t_plain:>11.1f}x | {drel:>11.1e}", flush=True)

    print()
    print(f"General FSC (3 observations, action-dependent transitions), ours only, {n_iter} iterations:")
    for length in (3, 100):
        for steps in sizes:
            episodes = [np.stack([rng.integers(0, 3, length), rng.integers(0, 3, length)], axis=1)
                        for _ in range(steps // length)]
            data = EpisodeSet(["o0", "o1", "o2"], ["a0", "a1", "a2"], episodes)
            times = []
            for merge in (True, False):
                bw = BaumWelch(n_states=3, n_restarts=1, max_iter=n_iter, tol=-np.inf, seed=0,
                               merge_duplicates=merge)
                t = time.perf_counter()
                bw.fit(data)
                times.append(time.perf_counter() - t)
            print(f"{steps:>7} steps, length {length:>3}: {times[0]:.3f}s (no merging {times[1]:.3f}s)")
    return 0


if __name__ == "__main__":
    from wheelchair_ppr.parallel import one_blas_thread

    with one_blas_thread():  # as the command line runs: the same models on any machine
        raise SystemExit(main())
