# Table V and Fig. 4 of the paper: the DDPG agent on the low state, and ResNet64 / ResNet128
# locators on the 8k retina's cortical images (and on a plain downscale), by the paper's protocol
# (100 noiseless episodes x 5 steps, the same episode seeds in every row).
#
# Makes the zoo's ddpg_dynamics, resnet64_retina, resnet128_retina and resnet64_downscale, and
# the evaluations in results/zoo/ (RESULTS.md "Table V and Fig. 4"; the oracle and cube-only
# rows of its Table V are any_object.yaml's, on the same episodes). Days on a 2-core CPU;
# `retinakit run experiments/table5.yaml --dry-run` prints the plan.
#
# Every stage with a `reference` made that shipped file: tests/test_experiment_recipes.py
# checks that the config below is the one it records, field by field. Where the shipped models
# were made in rounds (the first round's images, then guided ones), the stages are those rounds.
# A stage that made a shipped file (its `reference`) writes its artifact at that file's path
# under out_dir, so the last stage (report) prints the RESULTS.md section from this run.
name: table5
description: >
  Table V (the low-state agent with each locator) and Fig. 4 (each locator's error on one fresh
  test set) at a 320x200 camera with the shipped 8k retina, cortex x0.35.
out_dir: runs/table5
params:
  # the label convention every shipped artifact was made with (collect, evaluate: the object's
  # bounding-box centre; none recorded means that, retinakit.sim.centre)
  label_centre: box
  width: 320
  height: 200
  scale: 0.35
stages:
  retina:
    run: retina-build
    description: the shipped 8k SSNN tessellation for a 320x200 camera (seed 0)
    config: {nodes: 8000, seed: 0, width: "${params.width}", height: "${params.height}"}

  # --- the agent (Table V's dynamics row; the guided collections follow it) ---
  agent_dynamics:
    run: train-agent
    description: DDPG on [u, v, x, y] for 100k steps with the oracle's (u, v), seed 0
    out: agent_dynamics.h5
    config:
      state: dynamics
      locator: oracle
      steps: 100000
      seeds: [0]
      eval_every: 5000
      eval_episodes: 20
      learning_starts: 2000
      # the shipped agent predates train-agent's update option (it records none): it was
      # trained by SB3's own DDPG update, what update: sb3 runs today (the same maths as the
      # default, hand-fused one; not the same bits)
      update: sb3
    reference: model_cards/ddpg_dynamics/ddpg_dynamics.h5

  # --- the cube data of the zoo's retina locators: random exploration, then agent-guided ---
  random:
    run: collect
    description: 12,500 random-exploration images of the blue cube, straight to cortical images
    inputs: {retina: retina}
    config: {n: 12500, seed: 2, width: "${params.width}", height: "${params.height}",
             workers: 2, scale: "${params.scale}", label_centre: "${params.label_centre}"}
  guided:
    run: collect
    description: 5,000 images of episodes the agent guides (its action + noise 0.05)
    inputs: {retina: retina, policy: agent_dynamics}
    config: {n: 5000, seed: 3, width: "${params.width}", height: "${params.height}", workers: 2,
             scale: "${params.scale}", policy_fraction: 1.0, policy_noise_sigma: 0.05,
             label_centre: "${params.label_centre}"}
  guided2:
    run: collect
    description: 10,000 more guided images
    inputs: {retina: retina, policy: agent_dynamics}
    config: {n: 10000, seed: 4, width: "${params.width}", height: "${params.height}", workers: 2,
             scale: "${params.scale}", policy_fraction: 1.0, policy_noise_sigma: 0.05,
             label_centre: "${params.label_centre}"}
  mixed:
    run: merge
    inputs: {inputs: [random, guided]}
  cube:
    run: merge
    description: all three sets (the first two are resnet64_mixed's data, so its held-out
      episodes stay held out in the fine-tuning)
    inputs: {inputs: [random, guided, guided2]}

  # --- the zoo's cube-only ResNet64: trained on random + guided, then fine-tuned on all ---
  resnet64_mixed:
    run: train-vision
    inputs: {data: mixed}
    config: {arch: resnet64, epochs: 55, lr: 0.01, lr_patience: 10, precision: bf16, seed: 0}
  resnet64:
    run: train-vision
    inputs: {data: cube, init_from: resnet64_mixed}
    config: {arch: resnet64, epochs: 24, lr: 0.001, lr_patience: 3, precision: bf16, seed: 0}
    reference: model_cards/resnet64_retina/resnet64_retina.h5
  # the zoo's ResNet128: the same images, fp32, batch norm's statistics re-estimated from 100
  # training batches before each validation (--precise-bn), until the plateau at lr 1e-4
  resnet128:
    run: train-vision
    inputs: {data: cube}
    config: {arch: resnet128, epochs: 35, lr: 0.01, lr_patience: 3, min_lr: 0.0001,
             precision: fp32, precise_bn: 100, seed: 0}
    reference: model_cards/resnet128_retina/resnet128_retina.h5

  # --- the plain-downscale baseline: the first round's 3,000 images, 10 epochs ---
  round1_images:
    run: collect
    config: {n: 3000, seed: 1, width: "${params.width}", height: "${params.height}", workers: 1,
             label_centre: "${params.label_centre}"}
  round1_cortical:
    run: convert
    inputs: {images: round1_images, retina: retina}
    config: {scale: "${params.scale}"}
  round1_downscale:
    run: convert
    description: the same frames downscaled to the cortical images' pixel budget
    inputs: {images: round1_images, like: round1_cortical}
    config: {transform: downscale}
  downscale:
    run: train-vision
    inputs: {data: round1_downscale}
    config: {arch: resnet64, epochs: 10, lr: 0.01, lr_patience: 10, seed: 0}
    reference: model_cards/resnet64_downscale/resnet64_downscale.h5

  # --- Fig. 4's measure: every zoo locator on one fresh test set none was trained on ---
  test_images:
    run: collect
    description: 2,000 random-exploration images of the blue cube from 400 new episodes
    config: {n: 2000, seed: 60, width: "${params.width}", height: "${params.height}", workers: 2,
             label_centre: "${params.label_centre}"}
  test_cortical:
    run: convert
    inputs: {images: test_images, retina: retina}
    config: {scale: "${params.scale}"}
  test_downscale:
    run: convert
    inputs: {images: test_images, like: test_cortical}
    config: {transform: downscale}
  vision_resnet64_retina:
    run: evaluate-vision
    out: results/zoo/vision_resnet64_retina.h5
    inputs: {model: resnet64, data: test_cortical}
    config: {figures: figures/resnet64_retina}
    reference: results/zoo/vision_resnet64_retina.h5
  vision_resnet128_retina:
    run: evaluate-vision
    out: results/zoo/vision_resnet128_retina.h5
    inputs: {model: resnet128, data: test_cortical}
    config: {figures: figures/resnet128_retina}
    reference: results/zoo/vision_resnet128_retina.h5
  vision_resnet64_downscale:
    run: evaluate-vision
    out: results/zoo/vision_resnet64_downscale.h5
    inputs: {model: downscale, data: test_downscale}
    config: {figures: figures/resnet64_downscale}
    reference: results/zoo/vision_resnet64_downscale.h5
  vision_resnet64_retina_anyobject:
    run: evaluate-vision
    out: results/zoo/vision_resnet64_retina_anyobject.h5
    description: the any-object locator (any_object.yaml makes it) on the same cube images
    inputs: {model: model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5,
             data: test_cortical}
    config: {figures: figures/resnet64_retina_anyobject}
    reference: results/zoo/vision_resnet64_retina_anyobject.h5

  # --- Table V: the dynamics agent with each locator, the paper's protocol ---
  tablev_threshold:
    run: evaluate-agent
    out: results/zoo/tablev_threshold.h5
    description: the paper's colour threshold as the locator
    inputs: {agent: agent_dynamics}
    config: &tablev {locator: threshold, episodes: 100, steps: 5, seed: 2000000,
                     width: "${params.width}", height: "${params.height}",
                     label_centre: "${params.label_centre}"}
    reference: results/zoo/tablev_threshold.h5
  tablev_resnet128_retina:
    run: evaluate-agent
    out: results/zoo/tablev_resnet128_retina.h5
    inputs: {agent: agent_dynamics, vision: resnet128}
    config: {<<: *tablev, locator: vision}
    reference: results/zoo/tablev_resnet128_retina.h5
  tablev_resnet64_downscale:
    run: evaluate-agent
    out: results/zoo/tablev_resnet64_downscale.h5
    inputs: {agent: agent_dynamics, vision: downscale}
    config: {<<: *tablev, locator: vision}
    reference: results/zoo/tablev_resnet64_downscale.h5

  # --- the zoo entries, each with its evaluations ---
  ddpg_dynamics:
    run: card
    inputs: {artifact: agent_dynamics}
    config: {description: "DDPG on [u, v, x, y], 100k steps (Table V dynamics)"}
  resnet64_retina:
    run: card
    inputs: {artifact: resnet64, evaluations: [vision_resnet64_retina]}
    config:
      description: >-
        ResNet64 on 8k-retina cortical images (320x200 camera, cortex x 0.35): 12,500
        random-exploration + 15,000 agent-guided images (fine-tuned), run in bf16
  resnet128_retina:
    run: card
    inputs: {artifact: resnet128, evaluations: [vision_resnet128_retina, tablev_resnet128_retina]}
    config:
      description: >-
        ResNet128 (Table II) on the blue-cube data of the zoo's resnet64_retina
        (random-exploration and agent-guided images, 320x200, 8k retina), fp32, batch norm
        re-estimated from 100 batches before each validation (--precise-bn)
        (experiments/table5.yaml)
  resnet64_downscale:
    run: card
    inputs: {artifact: downscale, evaluations: [vision_resnet64_downscale,
                                                tablev_resnet64_downscale]}
    config:
      description: ResNet64 on camera images downscaled to the cortical pixel budget (baseline)

  # --- the section's tables in RESULTS.md, from the artifacts this run made (each at its
  # shipped path under out_dir) and the shipped files for the rest: into report.md
  # (-p stages.report.config.mode=write puts them into RESULTS.md and draws the figures)
  report:
    run: report
    inputs:
      after: [vision_resnet64_retina, vision_resnet128_retina, vision_resnet64_downscale,
                     vision_resnet64_retina_anyobject, tablev_threshold, tablev_resnet128_retina,
                     tablev_resnet64_downscale]
    config: {sections: [table5], mode: print, from_run: "${out_dir}"}
