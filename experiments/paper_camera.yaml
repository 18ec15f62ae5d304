# The paper's camera: 1280x800 frames through the 50k retina (the paper's lens) against a plain
# downscale of the same frames to the same pixel budget, ResNet64 on each by the same recipe
# until converged (--min-lr 1e-4), then a second round fine-tuned on more agent-guided images;
# the same comparison at 320x200 through the 8k retina; and the retina's locator looking at each
# frame from a grid of fixations (evaluate --fixations: the grid chosen on episodes of other
# seeds, 50 episodes per grid, then run once on Table V's and on a second sample of 100).
#
# Makes the zoo's resnet64_retina50k (the 1280x800 retina's round-2 network) and
# results/paper_camera/ (RESULTS.md "The paper's camera"). The 50k retina's cortex is at x0.2,
# what a 2-core CPU allows (the c1280 collects' scale; the paper's x0.7 wants a GPU). Each 1280x800
# network takes hours here. The two cameras' stages are written out one set each (c1280_*,
# c320_*): a stage's input names one stage, not one point of another's grid.
#
# Shipped artifacts made otherwise than below: the 1280x800 downscale round-2 network's looks
# (c1280_tablev_downscale_more_looks) were run from that training's partial file at its best
# epoch, which is the converged run's best epoch (with one look it gives its Table V row bit
# for bit); the 320x200 retina's round 2 was not finished (its stages have no reference).
# A stage that made a shipped file (its `reference`) writes its artifact at that file's path
# under out_dir, so the last stage (report) prints the RESULTS.md section from this run.
name: paper_camera
description: >
  ResNet64 on the 50k retina's cortical images of a 1280x800 camera against a plain downscale
  of the same frames, both converged, then fine-tuned on more guided images; the same at
  320x200 with the 8k retina; Table V with each, and with several looks per frame.
out_dir: runs/paper_camera
params:
  # the label convention every shipped artifact was made with (collect, evaluate: the object's
  # bounding-box centre; none recorded means that, retinakit.sim.centre)
  label_centre: box
  agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5
  # every network: ResNet64, SGD from lr 0.01, / 10 after 3 epochs without progress, until
  # the plateau at 1e-4 (50 epochs at most); round 2 from the round-1 weights at lr 0.001
  epochs: 50
  saccades: {"00625": 0.00625, "0125": 0.0125, "025": 0.025, "05": 0.05}
grid:
  looks: [9, 25]
  saccade: ["00625", "0125", "025", "05"]
stages:
  # ======================== 1280x800 ========================
  c1280_retina:
    run: retina-build
    out: 1280x800/retina.h5
    config: {nodes: 50000, seed: 0, width: 1280, height: 800, lens_width: 926}
  # random and guided episodes, each frame through the retina and downscaled (the
  # `c1280_random:downscale` output): no full-size frames kept
  c1280_random:
    run: collect
    out: 1280x800/random.h5
    inputs: {retina: c1280_retina}
    config: {n: 14000, seed: 30, width: 1280, height: 800, workers: 2, scale: 0.2,
             also_downscale: true, label_centre: "${params.label_centre}"}
  c1280_guided:
    run: collect
    out: 1280x800/guided.h5
    inputs: {retina: c1280_retina, policy: "${params.agent}"}
    config: {n: 6000, seed: 31, width: 1280, height: 800, workers: 2, scale: 0.2,
             also_downscale: true, policy_fraction: 1.0, label_centre: "${params.label_centre}"}
  c1280_guided_more:
    run: collect
    out: 1280x800/guided_more.h5
    inputs: {retina: c1280_retina, policy: "${params.agent}"}
    config: {n: 9000, seed: 32, width: 1280, height: 800, workers: 2, scale: 0.2,
             also_downscale: true, policy_fraction: 1.0, label_centre: "${params.label_centre}"}
  c1280_all_cortical:
    run: merge
    out: 1280x800/all_cortical.h5
    inputs: {inputs: [c1280_random, c1280_guided]}
  c1280_resnet64_cortical:
    run: train-vision
    out: 1280x800/resnet64_cortical.h5
    inputs: {data: c1280_all_cortical}
    config: &c1280_cortical {arch: resnet64, epochs: "${params.epochs}", lr: 0.01, lr_patience: 3,
                         min_lr: 0.0001, precision: fp32, seed: 0}
  c1280_vision_cortical:
    run: evaluate-vision
    out: results/paper_camera/1280x800/vision_cortical.h5
    inputs: {model: c1280_resnet64_cortical, data: c1280_all_cortical}
    config: {figures: figures/1280x800/cortical}
    reference: results/paper_camera/1280x800/vision_cortical.h5
  c1280_tablev_cortical:
    run: evaluate-agent
    out: results/paper_camera/1280x800/tablev_cortical.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_cortical}
    config: &c1280_tablev {locator: vision, episodes: 100, steps: 5, seed: 2000000, width: 1280,
                         height: 800, label_centre: "${params.label_centre}"}
    reference: results/paper_camera/1280x800/tablev_cortical.h5
  c1280_more_cortical:
    run: merge
    out: 1280x800/more_cortical.h5
    inputs: {inputs: [c1280_all_cortical, c1280_guided_more]}
  c1280_resnet64_cortical_more:
    run: train-vision
    out: 1280x800/resnet64_cortical_more.h5
    inputs: {data: c1280_more_cortical, init_from: c1280_resnet64_cortical}
    config: {<<: *c1280_cortical, lr: 0.001}
    reference: model_cards/resnet64_retina50k/resnet64_retina50k.h5
  c1280_vision_cortical_more:
    run: evaluate-vision
    out: results/paper_camera/1280x800/vision_cortical_more.h5
    inputs: {model: c1280_resnet64_cortical_more, data: c1280_more_cortical}
    config: {figures: figures/1280x800/cortical_more}
    reference: results/paper_camera/1280x800/vision_cortical_more.h5
  c1280_tablev_cortical_more:
    run: evaluate-agent
    out: results/paper_camera/1280x800/tablev_cortical_more.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_cortical_more}
    config: *c1280_tablev
    reference: results/paper_camera/1280x800/tablev_cortical_more.h5
  c1280_all_downscale:
    run: merge
    out: 1280x800/all_downscale.h5
    inputs: {inputs: ["c1280_random:downscale", "c1280_guided:downscale"]}
  c1280_resnet64_downscale:
    run: train-vision
    out: 1280x800/resnet64_downscale.h5
    inputs: {data: c1280_all_downscale}
    config: *c1280_cortical
  c1280_vision_downscale:
    run: evaluate-vision
    out: results/paper_camera/1280x800/vision_downscale.h5
    inputs: {model: c1280_resnet64_downscale, data: c1280_all_downscale}
    config: {figures: figures/1280x800/downscale}
    reference: results/paper_camera/1280x800/vision_downscale.h5
  c1280_tablev_downscale:
    run: evaluate-agent
    out: results/paper_camera/1280x800/tablev_downscale.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_downscale}
    config: *c1280_tablev
    reference: results/paper_camera/1280x800/tablev_downscale.h5
  c1280_more_downscale:
    run: merge
    out: 1280x800/more_downscale.h5
    inputs: {inputs: [c1280_all_downscale, "c1280_guided_more:downscale"]}
  c1280_resnet64_downscale_more:
    run: train-vision
    out: 1280x800/resnet64_downscale_more.h5
    inputs: {data: c1280_more_downscale, init_from: c1280_resnet64_downscale}
    config: {<<: *c1280_cortical, lr: 0.001}
  c1280_vision_downscale_more:
    run: evaluate-vision
    out: results/paper_camera/1280x800/vision_downscale_more.h5
    inputs: {model: c1280_resnet64_downscale_more, data: c1280_more_downscale}
    config: {figures: figures/1280x800/downscale_more}
    reference: results/paper_camera/1280x800/vision_downscale_more.h5
  c1280_tablev_downscale_more:
    run: evaluate-agent
    out: results/paper_camera/1280x800/tablev_downscale_more.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_downscale_more}
    config: *c1280_tablev
    reference: results/paper_camera/1280x800/tablev_downscale_more.h5
  # looking at each frame from a grid of fixations: the retina's network
  # (c1280_resnet64_cortical_more) on 50 episodes of other seeds, a single look and each grid
  c1280_centre:
    run: evaluate-agent
    out: results/paper_camera/1280x800/fixations/tablev_cortical_more_f1_centre.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_cortical_more}
    config: &c1280_tune {<<: *c1280_tablev, episodes: 50, seed: 5000000}
    reference: results/paper_camera/1280x800/fixations/tablev_cortical_more_f1_centre.h5
  c1280_grids:
    run: evaluate-agent
    grid: [looks, saccade]
    out: "results/paper_camera/1280x800/fixations/tablev_cortical_more_f${grid.looks}_s${grid.saccade}.h5"
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_cortical_more}
    config: {<<: *c1280_tune, fixations: "${grid.looks}",
             saccade: "${params.saccades.${grid.saccade}}"}
    reference: "results/paper_camera/1280x800/fixations/tablev_cortical_more_f${grid.looks}_s${grid.saccade}.h5"
  # the best grid there, on Table V's episodes with the retina's and the downscale's network,
  # and on a second sample of 100 new episodes beside the single look
  c1280_tablev_cortical_more_looks:
    run: evaluate-agent
    out: results/paper_camera/1280x800/tablev_cortical_more_looks.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_cortical_more}
    config: &c1280_best {<<: *c1280_tablev, fixations: 25, saccade: 0.0125}
    reference: results/paper_camera/1280x800/tablev_cortical_more_looks.h5
  c1280_tablev_downscale_more_looks:
    run: evaluate-agent
    out: results/paper_camera/1280x800/tablev_downscale_more_looks.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_downscale_more}
    config: *c1280_best
    reference: results/paper_camera/1280x800/tablev_downscale_more_looks.h5
  c1280_centre_second:
    run: evaluate-agent
    out: results/paper_camera/1280x800/fixations/tablev_cortical_more_f1_centre_second.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_cortical_more}
    config: {<<: *c1280_tablev, seed: 7000000}
    reference: results/paper_camera/1280x800/fixations/tablev_cortical_more_f1_centre_second.h5
  c1280_best_second:
    run: evaluate-agent
    out: results/paper_camera/1280x800/fixations/tablev_cortical_more_f25_s0125_second.h5
    inputs: {agent: "${params.agent}", vision: c1280_resnet64_cortical_more}
    config: {<<: *c1280_best, seed: 7000000}
    reference: results/paper_camera/1280x800/fixations/tablev_cortical_more_f25_s0125_second.h5
  # ======================== 320x200 ========================
  c320_retina:
    run: retina-build
    out: 320x200/retina.h5
    config: {nodes: 8000, seed: 0, width: 320, height: 200}
  # random and guided episodes, each frame through the retina and downscaled (the
  # `c320_random:downscale` output): no full-size frames kept
  c320_random:
    run: collect
    out: 320x200/random.h5
    inputs: {retina: c320_retina}
    config: {n: 14000, seed: 30, width: 320, height: 200, workers: 2, scale: 0.35,
             also_downscale: true, label_centre: "${params.label_centre}"}
  c320_guided:
    run: collect
    out: 320x200/guided.h5
    inputs: {retina: c320_retina, policy: "${params.agent}"}
    config: {n: 6000, seed: 31, width: 320, height: 200, workers: 2, scale: 0.35,
             also_downscale: true, policy_fraction: 1.0, label_centre: "${params.label_centre}"}
  c320_guided_more:
    run: collect
    out: 320x200/guided_more.h5
    inputs: {retina: c320_retina, policy: "${params.agent}"}
    config: {n: 9000, seed: 32, width: 320, height: 200, workers: 2, scale: 0.35,
             also_downscale: true, policy_fraction: 1.0, label_centre: "${params.label_centre}"}
  c320_all_cortical:
    run: merge
    out: 320x200/all_cortical.h5
    inputs: {inputs: [c320_random, c320_guided]}
  c320_resnet64_cortical:
    run: train-vision
    out: 320x200/resnet64_cortical.h5
    inputs: {data: c320_all_cortical}
    config: &c320_cortical {arch: resnet64, epochs: "${params.epochs}", lr: 0.01, lr_patience: 3,
                         min_lr: 0.0001, precision: fp32, seed: 0}
  c320_vision_cortical:
    run: evaluate-vision
    out: results/paper_camera/320x200/vision_cortical.h5
    inputs: {model: c320_resnet64_cortical, data: c320_all_cortical}
    config: {figures: figures/320x200/cortical}
    reference: results/paper_camera/320x200/vision_cortical.h5
  c320_tablev_cortical:
    run: evaluate-agent
    out: results/paper_camera/320x200/tablev_cortical.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_cortical}
    config: &c320_tablev {locator: vision, episodes: 100, steps: 5, seed: 2000000, width: 320,
                         height: 200, label_centre: "${params.label_centre}"}
    reference: results/paper_camera/320x200/tablev_cortical.h5
  c320_more_cortical:
    run: merge
    out: 320x200/more_cortical.h5
    inputs: {inputs: [c320_all_cortical, c320_guided_more]}
  c320_resnet64_cortical_more:
    run: train-vision
    out: 320x200/resnet64_cortical_more.h5
    inputs: {data: c320_more_cortical, init_from: c320_resnet64_cortical}
    config: {<<: *c320_cortical, lr: 0.001}
  c320_vision_cortical_more:
    run: evaluate-vision
    out: 320x200/vision_cortical_more.h5
    inputs: {model: c320_resnet64_cortical_more, data: c320_more_cortical}
    config: {figures: figures/320x200/cortical_more}
  c320_tablev_cortical_more:
    run: evaluate-agent
    out: 320x200/tablev_cortical_more.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_cortical_more}
    config: *c320_tablev
  c320_all_downscale:
    run: merge
    out: 320x200/all_downscale.h5
    inputs: {inputs: ["c320_random:downscale", "c320_guided:downscale"]}
  c320_resnet64_downscale:
    run: train-vision
    out: 320x200/resnet64_downscale.h5
    inputs: {data: c320_all_downscale}
    config: *c320_cortical
  c320_vision_downscale:
    run: evaluate-vision
    out: results/paper_camera/320x200/vision_downscale.h5
    inputs: {model: c320_resnet64_downscale, data: c320_all_downscale}
    config: {figures: figures/320x200/downscale}
    reference: results/paper_camera/320x200/vision_downscale.h5
  c320_tablev_downscale:
    run: evaluate-agent
    out: results/paper_camera/320x200/tablev_downscale.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_downscale}
    config: *c320_tablev
    reference: results/paper_camera/320x200/tablev_downscale.h5
  c320_more_downscale:
    run: merge
    out: 320x200/more_downscale.h5
    inputs: {inputs: [c320_all_downscale, "c320_guided_more:downscale"]}
  c320_resnet64_downscale_more:
    run: train-vision
    out: 320x200/resnet64_downscale_more.h5
    inputs: {data: c320_more_downscale, init_from: c320_resnet64_downscale}
    config: {<<: *c320_cortical, lr: 0.001}
  c320_vision_downscale_more:
    run: evaluate-vision
    out: results/paper_camera/320x200/vision_downscale_more.h5
    inputs: {model: c320_resnet64_downscale_more, data: c320_more_downscale}
    config: {figures: figures/320x200/downscale_more}
    reference: results/paper_camera/320x200/vision_downscale_more.h5
  c320_tablev_downscale_more:
    run: evaluate-agent
    out: results/paper_camera/320x200/tablev_downscale_more.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_downscale_more}
    config: *c320_tablev
    reference: results/paper_camera/320x200/tablev_downscale_more.h5
  # looking at each frame from a grid of fixations: the retina's network
  # (c320_resnet64_cortical) on 50 episodes of other seeds, a single look and each grid
  c320_centre:
    run: evaluate-agent
    out: results/paper_camera/320x200/fixations/tablev_cortical_f1_centre.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_cortical}
    config: &c320_tune {<<: *c320_tablev, episodes: 50, seed: 5000000}
    reference: results/paper_camera/320x200/fixations/tablev_cortical_f1_centre.h5
  c320_grids:
    run: evaluate-agent
    grid: [looks, saccade]
    out: "results/paper_camera/320x200/fixations/tablev_cortical_f${grid.looks}_s${grid.saccade}.h5"
    inputs: {agent: "${params.agent}", vision: c320_resnet64_cortical}
    config: {<<: *c320_tune, fixations: "${grid.looks}",
             saccade: "${params.saccades.${grid.saccade}}"}
    reference: "results/paper_camera/320x200/fixations/tablev_cortical_f${grid.looks}_s${grid.saccade}.h5"
  # the best grid there, on Table V's episodes with the retina's and the downscale's network,
  # and on a second sample of 100 new episodes beside the single look
  c320_tablev_cortical_looks:
    run: evaluate-agent
    out: results/paper_camera/320x200/tablev_cortical_looks.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_cortical}
    config: &c320_best {<<: *c320_tablev, fixations: 9, saccade: 0.025}
    reference: results/paper_camera/320x200/tablev_cortical_looks.h5
  c320_tablev_downscale_looks:
    run: evaluate-agent
    out: results/paper_camera/320x200/tablev_downscale_looks.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_downscale}
    config: *c320_best
    reference: results/paper_camera/320x200/tablev_downscale_looks.h5
  c320_centre_second:
    run: evaluate-agent
    out: results/paper_camera/320x200/fixations/tablev_cortical_f1_centre_second.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_cortical}
    config: {<<: *c320_tablev, seed: 7000000}
    reference: results/paper_camera/320x200/fixations/tablev_cortical_f1_centre_second.h5
  c320_best_second:
    run: evaluate-agent
    out: results/paper_camera/320x200/fixations/tablev_cortical_f9_s025_second.h5
    inputs: {agent: "${params.agent}", vision: c320_resnet64_cortical}
    config: {<<: *c320_best, seed: 7000000}
    reference: results/paper_camera/320x200/fixations/tablev_cortical_f9_s025_second.h5

  # ======================== the zoo entry ========================
  resnet64_retina50k:
    run: card
    inputs: {artifact: c1280_resnet64_cortical_more,
             evaluations: [c1280_vision_cortical_more, c1280_tablev_cortical_more,
                           c1280_tablev_cortical_more_looks]}
    config:
      description: >-
        ResNet64 on 50k-retina cortical images (1280x800 camera, the paper's lens, cortex x
        0.2); random + guided blue-cube images, then fine-tuned with more guided images. As a
        locator, use it with 25 looks per frame (evaluate --locator vision --fixations 25
        --saccade 0.0125: 25 retina passes and one batched forward per frame): the agent ends
        nearer the cube

  # --- the section's tables in RESULTS.md, from the artifacts this run made (each at its
  # shipped path under out_dir) and the shipped files for the rest: into report.md
  # (-p stages.report.config.mode=write puts them into RESULTS.md and draws the figures)
  report:
    run: report
    inputs:
      after: [c1280_vision_cortical, c1280_tablev_cortical,
                     c1280_vision_cortical_more, c1280_tablev_cortical_more,
                     c1280_vision_downscale, c1280_tablev_downscale,
                     c1280_vision_downscale_more, c1280_tablev_downscale_more, c1280_centre,
                     c1280_grids, c1280_tablev_cortical_more_looks,
                     c1280_tablev_downscale_more_looks, c1280_centre_second,
                     c1280_best_second, c320_vision_cortical, c320_tablev_cortical,
                     c320_vision_cortical_more, c320_tablev_cortical_more,
                     c320_vision_downscale, c320_tablev_downscale, c320_vision_downscale_more,
                     c320_tablev_downscale_more, c320_centre, c320_grids,
                     c320_tablev_cortical_looks, c320_tablev_downscale_looks,
                     c320_centre_second, c320_best_second]
    config: {sections: [paper_camera], mode: print, from_run: "${out_dir}"}
