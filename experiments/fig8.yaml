# Fig. 8 of the paper: DDPG on the low state and on ResNet features (+ the arm's (x, y)), 100k
# steps, three seeds per state (the same seeds 0, 1, 2 for exploration noise, cube spawns and
# initial weights: the paper's fairness rule), then Table V (100 episodes x 5 steps) of every
# seed's final agent and of its best snapshot (its agent at its best noiseless evaluation during
# training, which train-agent keeps: SB3 EvalCallback's best_model); one seed each of the mixed
# state features+uv, of the any-object ResNet's features and of the earlier ResNet128's
# features, plain and standardised.
#
# The low state's three seeds are experiments/algos.yaml's DDPG runs (the same configuration,
# one seed per run, results/algos/): `retinakit run experiments/algos.yaml` reruns them; this
# file's report reads them from there.
#
# Makes the zoo's ddpg_resnet64_features and ddpg_resnet128_features (each: its run's seed 0 at
# its best snapshot, `snapshot: best`), and results/fig8/ (RESULTS.md "Fig. 8"). The agents
# (6-12 MB each) are not shipped: results/fig8/training_NAME.json holds each one's training
# record (config, seeds, curves, wall times and the training diagnostics: Q, losses, actions at
# the clamp, gradient norms, normaliser and features statistics), written from the agent by
# retinakit.report.fig8.extract, and each training stage names that record as its reference; a
# run writes the agent itself (results/fig8/NAME.h5 under out_dir), which its report reads. A
# features agent carries its ResNet inside its file.
#
# The ResNets are table5.yaml's zoo models (files below), except the earlier ResNet128 (fp32,
# batch norm's running averages, 20 epochs): its stages (the cube data of table5.yaml again,
# the same seeds) are here (its config: the one the zoo's ddpg_resnet128_features.h5 recorded
# under /vision_model until issue #58 replaced that agent; see git history).
# A stage that made a shipped file (its `reference`) writes its artifact at that file's path
# under out_dir, so the last stage (report) prints the RESULTS.md section from this run.
name: fig8
description: >
  DDPG on the low state and on the 64- and 128-d features of the zoo's cube-only ResNets,
  100k steps, three seeds each, with Table V of each state's primary seed.
out_dir: runs/fig8
params:
  # the label convention every shipped artifact was made with (collect, evaluate: the object's
  # bounding-box centre; none recorded means that, retinakit.sim.centre)
  label_centre: box
  width: 320
  height: 200
  scale: 0.35
  agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5
  resnet64: model_cards/resnet64_retina/resnet64_retina.h5
  resnet128: model_cards/resnet128_retina/resnet128_retina.h5
  anyobject: model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
grid:
  seed: [0, 1, 2]
stages:
  # --- the features of each ResNet (the low state: algos.yaml's DDPG runs) ---
  features_resnet64_retina:
    run: train-agent
    out: results/fig8/features_resnet64_retina.h5
    inputs: {vision: "${params.resnet64}"}
    config: &features {state: features, locator: oracle, steps: 100000, seeds: [0, 1, 2],
                       eval_every: 5000, eval_episodes: 20, learning_starts: 2000,
                       width: "${params.width}", height: "${params.height}"}
    reference: model_cards/ddpg_resnet64_features/ddpg_resnet64_features.h5
  features_resnet128_retina:
    run: train-agent
    out: results/fig8/features_resnet128_retina.h5
    description: the zoo's ResNet128 (trained with --precise-bn)
    inputs: {vision: "${params.resnet128}"}
    config: *features
    reference: model_cards/ddpg_resnet128_features/ddpg_resnet128_features.h5
  features_uv_resnet64_retina:
    run: train-agent
    out: results/fig8/features_uv_resnet64_retina.h5
    description: the mixed state the paper suggests, ResNet64 features + its (u, v) + (x, y)
    inputs: {vision: "${params.resnet64}"}
    config: {<<: *features, state: features+uv, seeds: [0]}
    reference: results/fig8/training_features_uv_resnet64_retina.json
  features_resnet64_retina_anyobject:
    run: train-agent
    out: results/fig8/features_resnet64_retina_anyobject.h5
    inputs: {vision: "${params.anyobject}"}
    config: {<<: *features, seeds: [0]}
    reference: results/fig8/training_features_resnet64_retina_anyobject.json

  # --- the earlier ResNet128 and its agents (the zoo's ddpg_resnet128_features) ---
  retina:
    run: retina-build
    config: {nodes: 8000, seed: 0, width: "${params.width}", height: "${params.height}"}
  random:
    run: collect
    inputs: {retina: retina}
    config: &capture {n: 12500, seed: 2, width: "${params.width}", height: "${params.height}",
                      workers: 2, scale: "${params.scale}", label_centre: "${params.label_centre}"}
  guided:
    run: collect
    inputs: {retina: retina, policy: "${params.agent}"}
    config: {<<: *capture, n: 5000, seed: 3, policy_fraction: 1.0, policy_noise_sigma: 0.05}
  guided2:
    run: collect
    inputs: {retina: retina, policy: "${params.agent}"}
    config: {<<: *capture, n: 10000, seed: 4, policy_fraction: 1.0, policy_noise_sigma: 0.05}
  cube:
    run: merge
    inputs: {inputs: [random, guided, guided2]}
  resnet128_fp32:
    run: train-vision
    inputs: {data: cube}
    config: {arch: resnet128, epochs: 20, lr: 0.01, lr_patience: 3, precision: fp32, seed: 0}
  features_resnet128_fp32:
    run: train-agent
    inputs: {vision: resnet128_fp32}
    config: *features
    reference: results/fig8/training_features_resnet128_fp32.json
  features_std_resnet128_retina:
    run: train-agent
    out: results/fig8/features_std_resnet128_retina.h5
    description: the same features standardised by their running mean and std
    inputs: {vision: resnet128_fp32}
    config: {<<: *features, seeds: [0], standardise_features: true}
    reference: results/fig8/training_features_std_resnet128_retina.json
  # that network on Fig. 4's test set (table5.yaml's, the same seeds) and as the dynamics
  # agent's locator
  test_images:
    run: collect
    config: {n: 2000, seed: 60, width: "${params.width}", height: "${params.height}", workers: 2,
             label_centre: "${params.label_centre}"}
  test_cortical:
    run: convert
    inputs: {images: test_images, retina: retina}
    config: {scale: "${params.scale}"}
  resnet128_fp32_test:
    run: evaluate-vision
    out: results/resnet128/fp32_vision_test.h5
    inputs: {model: resnet128_fp32, data: test_cortical}
    reference: results/resnet128/fp32_vision_test.h5
  resnet128_fp32_tablev:
    run: evaluate-agent
    out: results/resnet128/fp32_tablev.h5
    inputs: {agent: "${params.agent}", vision: resnet128_fp32}
    config: &tablev {episodes: 100, steps: 5, seed: 2000000, width: "${params.width}",
                     height: "${params.height}", locator: vision,
                     label_centre: "${params.label_centre}"}
    reference: results/resnet128/fp32_tablev.h5

  # --- Table V of every seed of the paper's features states: its final agent, its best
  # snapshot ---
  tablev_features_resnet64_retina:
    run: evaluate-agent
    grid: [seed]
    out: "results/fig8/tablev_features_resnet64_retina_seed${grid.seed}.h5"
    inputs: {agent: features_resnet64_retina}
    config: &own {<<: *tablev, locator: null, agent_seed: "${grid.seed}"}
    reference: "results/fig8/tablev_features_resnet64_retina_seed${grid.seed}.h5"
  tablev_best_features_resnet64_retina:
    run: evaluate-agent
    grid: [seed]
    out: "results/fig8/tablev_best_features_resnet64_retina_seed${grid.seed}.h5"
    inputs: {agent: features_resnet64_retina}
    config: {<<: *own, snapshot: best}
    reference: "results/fig8/tablev_best_features_resnet64_retina_seed${grid.seed}.h5"
  tablev_features_resnet128_retina:
    run: evaluate-agent
    grid: [seed]
    out: "results/fig8/tablev_features_resnet128_retina_seed${grid.seed}.h5"
    inputs: {agent: features_resnet128_retina}
    config: *own
    reference: "results/fig8/tablev_features_resnet128_retina_seed${grid.seed}.h5"
  tablev_best_features_resnet128_retina:
    run: evaluate-agent
    grid: [seed]
    out: "results/fig8/tablev_best_features_resnet128_retina_seed${grid.seed}.h5"
    inputs: {agent: features_resnet128_retina}
    config: {<<: *own, snapshot: best}
    reference: "results/fig8/tablev_best_features_resnet128_retina_seed${grid.seed}.h5"

  # --- Table V of the other states' primary seed (its final agent) ---
  tablev_features_uv_resnet64_retina:
    run: evaluate-agent
    out: results/fig8/tablev_features_uv_resnet64_retina.h5
    inputs: {agent: features_uv_resnet64_retina}
    config: &primary {<<: *tablev, locator: null}
    reference: results/fig8/tablev_features_uv_resnet64_retina.h5
  tablev_features_resnet64_retina_anyobject:
    run: evaluate-agent
    out: results/fig8/tablev_features_resnet64_retina_anyobject.h5
    inputs: {agent: features_resnet64_retina_anyobject}
    config: *primary
    reference: results/fig8/tablev_features_resnet64_retina_anyobject.h5
  tablev_features_resnet128_fp32:
    run: evaluate-agent
    out: results/fig8/tablev_features_resnet128_fp32.h5
    inputs: {agent: features_resnet128_fp32}
    config: *primary
    reference: results/fig8/tablev_features_resnet128_fp32.h5
  tablev_features_std_resnet128_retina:
    run: evaluate-agent
    out: results/fig8/tablev_features_std_resnet128_retina.h5
    inputs: {agent: features_std_resnet128_retina}
    config: *primary
    reference: results/fig8/tablev_features_std_resnet128_retina.h5

  # --- the zoo entries: seed 0 of each run at its best snapshot ---
  ddpg_resnet64_features:
    run: card
    inputs: {artifact: features_resnet64_retina,
             evaluations: ["tablev_best_features_resnet64_retina[seed=0]"]}
    config:
      snapshot: best
      description: >-
        DDPG on the 64-d features of the zoo's resnet64_retina + (x, y), 100k steps (Fig. 8;
        seeds 0, 1, 2: RESULTS.md has every seed's Table V)
  ddpg_resnet128_features:
    run: card
    inputs: {artifact: features_resnet128_retina,
             evaluations: ["tablev_best_features_resnet128_retina[seed=0]"]}
    config:
      snapshot: best
      description: >-
        DDPG on the 128-d features of the zoo's resnet128_retina (trained with --precise-bn;
        the network is carried inside this file) + (x, y), 100k steps (Fig. 8; seeds 0, 1, 2:
        RESULTS.md has every seed's Table V)

  # --- the section's tables in RESULTS.md, from the artifacts this run made (each at its
  # shipped path under out_dir) and the shipped files for the rest: into report.md
  # (-p stages.report.config.mode=write puts them into RESULTS.md and draws the figures)
  report:
    run: report
    inputs:
      after: [tablev_features_resnet64_retina, tablev_best_features_resnet64_retina,
              tablev_features_resnet128_retina, tablev_best_features_resnet128_retina,
              tablev_features_uv_resnet64_retina, tablev_features_resnet64_retina_anyobject,
              tablev_features_resnet128_fp32, tablev_features_std_resnet128_retina,
              resnet128_fp32_test, resnet128_fp32_tablev]
    config: {sections: [fig8], mode: print, from_run: "${out_dir}"}
