# Why a retina (issue #60): the task variants where detail at the centre of the view should matter
# (retinakit.sim.tasks: small, lookalike, clutter), each seen through three front ends at the same
# pixel budget (the 8k retina's 42x76 cortical image at x0.35): the retina's cortical image, a
# plain downscale of the whole frame, and the frame's centre window at full resolution (the
# fovea alone). One ResNet64 per task and front end, trained the same way from the same frames;
# its locator error on the held-out episodes, and Table V (the paper's protocol: the zoo's
# low-state dynamics agent driven by the locator, 100 episodes of 5 steps) with each, and with
# the retina's recommended 9 looks (RESULTS.md "The paper's camera": 9 fixations, saccade 0.025).
#
# Sized to a 2-core CPU shared with other training runs: 320x200 frames, 1,000 images per task
# (half the episodes guided by the agent), each network fine-tuned 4 epochs from its front end's
# locator of the paper's task, Table V at the paper's 100 episodes per row, the locator's seeds
# 0, 1, 2 (seed 0: the plain stages; 1 and 2: the *_seed stages over grid.seed). The 1280x800
# camera with the 50k retina (cortex 54x104 at x0.2) would want ~16x the rendering per frame
# and the paper camera's 20k images per task: hours per network here, minutes on a GPU. Two
# files are not stages:
# `python -m retinakit.report.why_retina costs runs/why_retina` measures the cost per frame
# (results/why_retina/costs.json) and `... examples runs/why_retina` keeps one frame of each
# task through each front end (results/why_retina/examples.h5). The report stage prints
# RESULTS.md's section from this run (-p stages.report.config.mode=write writes it).
name: why_retina
description: >
  Retina vs plain downscale vs centre crop at the same pixel budget (the 8k retina's 42x76 cortex,
  320x200 camera) on three task variants (small cubes, a target among look-alikes, cluttered
  tables): a ResNet64 locator per task and front end, its error, and Table V with each.
out_dir: runs/why_retina
params:
  agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5
  zoo_retina: model_cards/resnet64_retina/resnet64_retina.h5
  zoo_downscale: model_cards/resnet64_downscale/resnet64_downscale.h5
  label_centre: box
  n: 1000
  epochs: 4
  episodes: 100
  # each task's collect seed (distinct data per task)
  seeds: {small: 6000, lookalike: 6100, clutter: 6200}
grid:
  task: [small, lookalike, clutter]
  # the locator's seeds beyond seed 0 (the stages above are seed 0: train-vision's seed draws the
  # held-out episodes and the batches' order; every seed starts from the same zoo locator)
  seed: [1, 2]
stages:
  retina:
    run: retina-build
    config: {nodes: 8000, seed: 0, width: 320, height: 200}
  # full-size frames kept (320x200 is small), then each front end from the same frames
  images:
    run: collect
    grid: [task]
    out: "${grid.task}/images.h5"
    inputs: {policy: "${params.agent}"}
    config: {n: "${params.n}", seed: "${params.seeds.${grid.task}}", width: 320, height: 200,
             task: "${grid.task}", workers: 2, policy_fraction: 0.5, label_centre: "${params.label_centre}"}
  retina_data:
    run: convert
    grid: [task]
    out: "${grid.task}/retina.h5"
    inputs: {images: images, retina: retina}
    config: {scale: 0.35}
  downscale_data:
    run: convert
    grid: [task]
    out: "${grid.task}/downscale.h5"
    inputs: {images: images, like: retina_data}
    config: {transform: downscale}
  crop_data:
    run: convert
    grid: [task]
    out: "${grid.task}/crop.h5"
    inputs: {images: images, like: retina_data}
    config: {transform: crop}
  # one recipe for every network: ResNet64 fine-tuned from its front end's locator of the
  # paper's task (the zoo's resnet64_retina and resnet64_downscale, both 42x76 at 320x200; the
  # crop from the downscale's, as no network was trained on crops: camera pixels both), SGD at
  # lr 0.001, a fixed number of epochs, held-out episodes for validation
  net_retina:
    run: train-vision
    grid: [task]
    out: "${grid.task}/net_retina.h5"
    inputs: {data: retina_data, init_from: "${params.zoo_retina}"}
    config: &net {arch: resnet64, epochs: "${params.epochs}", lr: 0.001, lr_patience: 2,
                  precision: fp32, seed: 0, num_threads: 1, checkpoint_minutes: 3}
  net_downscale:
    run: train-vision
    grid: [task]
    out: "${grid.task}/net_downscale.h5"
    inputs: {data: downscale_data, init_from: "${params.zoo_downscale}"}
    config: *net
  net_crop:
    run: train-vision
    grid: [task]
    out: "${grid.task}/net_crop.h5"
    inputs: {data: crop_data, init_from: "${params.zoo_downscale}"}
    config: *net
  vision_retina:
    run: evaluate-vision
    grid: [task]
    out: "results/why_retina/${grid.task}/vision_retina.h5"
    inputs: {model: net_retina, data: retina_data}
    config: {figures: "figures/${grid.task}/retina", num_threads: 1}
    reference: "results/why_retina/${grid.task}/vision_retina.h5"
  vision_downscale:
    run: evaluate-vision
    grid: [task]
    out: "results/why_retina/${grid.task}/vision_downscale.h5"
    inputs: {model: net_downscale, data: downscale_data}
    config: {figures: "figures/${grid.task}/downscale", num_threads: 1}
    reference: "results/why_retina/${grid.task}/vision_downscale.h5"
  vision_crop:
    run: evaluate-vision
    grid: [task]
    out: "results/why_retina/${grid.task}/vision_crop.h5"
    inputs: {model: net_crop, data: crop_data}
    config: {figures: "figures/${grid.task}/crop", num_threads: 1}
    reference: "results/why_retina/${grid.task}/vision_crop.h5"
  # Table V: the zoo's dynamics agent on each locator's (u, v), the task's own scene
  tablev_retina:
    run: evaluate-agent
    grid: [task]
    out: "results/why_retina/${grid.task}/tablev_retina.h5"
    inputs: {agent: "${params.agent}", vision: net_retina}
    config: &tablev {locator: vision, episodes: "${params.episodes}", steps: 5, seed: 2000000,
                     width: 320, height: 200, task: "${grid.task}",
                     label_centre: "${params.label_centre}"}
    reference: "results/why_retina/${grid.task}/tablev_retina.h5"
  tablev_downscale:
    run: evaluate-agent
    grid: [task]
    out: "results/why_retina/${grid.task}/tablev_downscale.h5"
    inputs: {agent: "${params.agent}", vision: net_downscale}
    config: *tablev
    reference: "results/why_retina/${grid.task}/tablev_downscale.h5"
  tablev_crop:
    run: evaluate-agent
    grid: [task]
    out: "results/why_retina/${grid.task}/tablev_crop.h5"
    inputs: {agent: "${params.agent}", vision: net_crop}
    config: *tablev
    reference: "results/why_retina/${grid.task}/tablev_crop.h5"
  tablev_retina_looks:
    run: evaluate-agent
    grid: [task]
    out: "results/why_retina/${grid.task}/tablev_retina_looks.h5"
    inputs: {agent: "${params.agent}", vision: net_retina}
    config: {<<: *tablev, fixations: 9, saccade: 0.025}
    reference: "results/why_retina/${grid.task}/tablev_retina_looks.h5"
  # --- the same networks at the locator's other seeds (grid.seed), their locator error and
  # Table V (the retina's 9 looks too)
  net_retina_seed:
    run: train-vision
    grid: [task, seed]
    out: "${grid.task}/net_retina_seed${grid.seed}.h5"
    inputs: {data: retina_data, init_from: "${params.zoo_retina}"}
    config: &seednet {<<: *net, seed: "${grid.seed}"}
  net_downscale_seed:
    run: train-vision
    grid: [task, seed]
    out: "${grid.task}/net_downscale_seed${grid.seed}.h5"
    inputs: {data: downscale_data, init_from: "${params.zoo_downscale}"}
    config: *seednet
  net_crop_seed:
    run: train-vision
    grid: [task, seed]
    out: "${grid.task}/net_crop_seed${grid.seed}.h5"
    inputs: {data: crop_data, init_from: "${params.zoo_downscale}"}
    config: *seednet
  vision_retina_seed:
    run: evaluate-vision
    grid: [task, seed]
    out: "results/why_retina/${grid.task}/vision_retina_seed${grid.seed}.h5"
    inputs: {model: net_retina_seed, data: retina_data}
    config: {figures: "figures/${grid.task}/retina_seed${grid.seed}", num_threads: 1}
    reference: "results/why_retina/${grid.task}/vision_retina_seed${grid.seed}.h5"
  vision_downscale_seed:
    run: evaluate-vision
    grid: [task, seed]
    out: "results/why_retina/${grid.task}/vision_downscale_seed${grid.seed}.h5"
    inputs: {model: net_downscale_seed, data: downscale_data}
    config: {figures: "figures/${grid.task}/downscale_seed${grid.seed}", num_threads: 1}
    reference: "results/why_retina/${grid.task}/vision_downscale_seed${grid.seed}.h5"
  vision_crop_seed:
    run: evaluate-vision
    grid: [task, seed]
    out: "results/why_retina/${grid.task}/vision_crop_seed${grid.seed}.h5"
    inputs: {model: net_crop_seed, data: crop_data}
    config: {figures: "figures/${grid.task}/crop_seed${grid.seed}", num_threads: 1}
    reference: "results/why_retina/${grid.task}/vision_crop_seed${grid.seed}.h5"
  tablev_retina_seed:
    run: evaluate-agent
    grid: [task, seed]
    out: "results/why_retina/${grid.task}/tablev_retina_seed${grid.seed}.h5"
    inputs: {agent: "${params.agent}", vision: net_retina_seed}
    config: *tablev
    reference: "results/why_retina/${grid.task}/tablev_retina_seed${grid.seed}.h5"
  tablev_downscale_seed:
    run: evaluate-agent
    grid: [task, seed]
    out: "results/why_retina/${grid.task}/tablev_downscale_seed${grid.seed}.h5"
    inputs: {agent: "${params.agent}", vision: net_downscale_seed}
    config: *tablev
    reference: "results/why_retina/${grid.task}/tablev_downscale_seed${grid.seed}.h5"
  tablev_crop_seed:
    run: evaluate-agent
    grid: [task, seed]
    out: "results/why_retina/${grid.task}/tablev_crop_seed${grid.seed}.h5"
    inputs: {agent: "${params.agent}", vision: net_crop_seed}
    config: *tablev
    reference: "results/why_retina/${grid.task}/tablev_crop_seed${grid.seed}.h5"
  tablev_retina_looks_seed:
    run: evaluate-agent
    grid: [task, seed]
    out: "results/why_retina/${grid.task}/tablev_retina_looks_seed${grid.seed}.h5"
    inputs: {agent: "${params.agent}", vision: net_retina_seed}
    config: {<<: *tablev, fixations: 9, saccade: 0.025}
    reference: "results/why_retina/${grid.task}/tablev_retina_looks_seed${grid.seed}.h5"
  # --- the section's tables (RESULTS.md "Why a retina") from this run's artifacts
  report:
    run: report
    inputs:
      after: [vision_retina, vision_downscale, vision_crop, tablev_retina, tablev_downscale,
              tablev_crop, tablev_retina_looks, vision_retina_seed, vision_downscale_seed,
              vision_crop_seed, tablev_retina_seed, tablev_downscale_seed, tablev_crop_seed,
              tablev_retina_looks_seed]
    config: {sections: [why_retina], mode: print, from_run: "${out_dir}"}
