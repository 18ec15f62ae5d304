"""Training-loop steps/s of each `train-agent --algo` on the dynamics state, in one process.

    python scripts/algos_speed.py [--steps 2000] [--threads 1] [--rounds 2]

Each algorithm's model (the paper's config, oracle (u, v)) first takes its warm-up steps and a
few updates, then ``--steps`` training steps (one environment step and one gradient step each)
are timed, split into ``--rounds`` alternating rounds (ddpg, td3, sac, then the reverse) so
that a drift of the machine's speed touches every algorithm alike. Prints steps/s and the
ratio to DDPG's (its hand-fused update; TD3 and SAC take SB3's own updates).
"""

from __future__ import annotations

import argparse
import time

from retinakit.agent.algorithms import ALGORITHMS
from retinakit.agent.train import TrainAgentConfig, _make_vec_env, _new_model
from retinakit.threads import set_threads


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    set_threads(args.threads)
    models, venvs = {}, []
    for algo in ALGORITHMS:
        cfg = TrainAgentConfig(algo=algo, learning_starts=200, torch_threads=args.threads)
        venv = _make_vec_env(cfg, None)
        venvs.append(venv)
        model = _new_model(cfg, venv, 0)
        model.learn(cfg.learning_starts + 50)  # past the warm-up, the first updates done
        models[algo] = model
    elapsed = dict.fromkeys(ALGORITHMS, 0.0)
    per_round = max(1, args.steps // args.rounds)
    for index in range(args.rounds):
        for algo in ALGORITHMS if index % 2 == 0 else ALGORITHMS[::-1]:
            start = time.perf_counter()
            models[algo].learn(per_round, reset_num_timesteps=False)
            elapsed[algo] += time.perf_counter() - start
    rates = {algo: per_round * args.rounds / elapsed[algo] for algo in ALGORITHMS}
    for algo in ALGORITHMS:
        print(f"{algo}: {rates[algo]:.1f} steps/s ({per_round * args.rounds} steps, "
              f"{elapsed[algo]:.1f} s), {rates[algo] / rates['ddpg']:.2f}x DDPG's")
    for venv in venvs:
        venv.close()


if __name__ == "__main__":
    main()
