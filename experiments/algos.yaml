# DDPG, TD3 and SAC (train-agent --algo) on the low state (the oracle's (u, v) and the arm's
# (x, y)), by the Fig. 8 protocol: 100k steps, a curve point of 20 noiseless episodes every 5k
# steps, 2k warm-up steps, seeds 0, 1, 2 (one agent per algorithm and seed, so each run is one
# resumable file); then Table V (100 episodes x 5 steps, the same episode seeds as every row,
# 320x200 camera) of each run's final agent and of its best snapshot (`--snapshot best`: SB3
# EvalCallback's best_model).
#
# Makes results/algos/ (RESULTS.md "TD3, SAC and DDPG on the low state", issue #57). The agents
# (11 MB each, with their training state) are not shipped: results/algos/training_NAME.json
# holds each one's training record (config, seed, curve, wall time), written from the agent by
# retinakit.report.fig8.extract, and each training stage names that record as its reference; a
# run writes the agent itself (results/algos/NAME.h5 under out_dir), which its report reads.
# A stage that made a shipped file (its `reference`) writes its artifact at that file's path
# under out_dir, so the last stage (report) prints the RESULTS.md section from this run.
name: algos
description: >
  DDPG, TD3 and SAC on the dynamics state, 100k steps x 3 seeds each, with Table V of every
  run's final agent and best snapshot.
out_dir: runs/algos
params:
  # the label convention every shipped artifact was made with (none recorded means box)
  label_centre: box
grid:
  algo: [ddpg, td3, sac]
  seed: [0, 1, 2]
stages:
  agent:
    run: train-agent
    grid: [algo, seed]
    out: "results/algos/${grid.algo}_seed${grid.seed}.h5"
    config: {state: dynamics, locator: oracle, algo: "${grid.algo}", seeds: ["${grid.seed}"],
             steps: 100000, eval_every: 5000, eval_episodes: 20, learning_starts: 2000,
             torch_threads: 1}
    reference: "results/algos/training_${grid.algo}_seed${grid.seed}.json"
  tablev:
    run: evaluate-agent
    grid: [algo, seed]
    out: "results/algos/tablev_${grid.algo}_seed${grid.seed}.h5"
    inputs: {agent: agent}
    config: &tablev {episodes: 100, steps: 5, seed: 2000000, width: 320, height: 200,
                     snapshot: final, label_centre: "${params.label_centre}"}
    reference: "results/algos/tablev_${grid.algo}_seed${grid.seed}.h5"
  tablev_best:
    run: evaluate-agent
    grid: [algo, seed]
    out: "results/algos/tablev_best_${grid.algo}_seed${grid.seed}.h5"
    inputs: {agent: agent}
    config: {<<: *tablev, snapshot: best}
    reference: "results/algos/tablev_best_${grid.algo}_seed${grid.seed}.h5"

  # --- the section's tables, from this run's artifacts: into report.md
  # (-p stages.report.config.mode=write puts them into RESULTS.md and draws the figure)
  report:
    run: report
    inputs:
      after: [tablev, tablev_best]
    config: {sections: [algos], mode: print, from_run: "${out_dir}"}
