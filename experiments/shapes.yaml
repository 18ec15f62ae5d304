# Awkward shapes (issue #58 item 5): the any-object locator fine-tuned on labels at the object's
# core (retinakit.sim.centre; docs/concepts/object-centre.md), then the generalisation benchmark
# by shape family: the zoo's dynamics agent on each locator's (u, v), 25 fixations, 320x200, the
# same episode seeds in every group, `by_family` in each evaluation's metrics. Two evaluations
# per model (the kinds trained on, and the awkward families, held back ones included); the
# fine-tuned model on its label, the zoo's model on the label it was trained on (box), and the
# zoo's model judged by the core label (what the label alone changes).
#
# The measured model (results/anyobject/anyobject_shapes.json) was fine-tuned on the first half
# of the data alone (the second was stopped for time): `-p params.train_data=merged` trains on
# both halves. `python -m retinakit.report.shapes runs/shapes` pools the evaluations by
# family into that JSON.
name: shapes
description: >
  The any-object locator fine-tuned on core labels, and the by-family generalisation benchmark
  of it and of the zoo's model on awkward shapes (L, T, arm; handles, U and a mug held back).
out_dir: runs/shapes
params:
  agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5
  zoo: model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
  epochs: 2
  episodes: 30
  train_data: shapes0
  models:
    core: {label: core}
    zoo_box: {label: box}
    zoo_core: {label: core}
  parts:
    a: cube,primitives,random-test,duck,teddy
    b: awkward-train,handle,ushape,objects/mug.urdf
grid:
  group: [a, b]
stages:
  retina:
    run: retina-build
    config: {nodes: 8000, seed: 0, width: 320, height: 200}
  # two halves (seeds 5800, 5801), merged
  shapes0:
    run: collect
    inputs: &collect_inputs {retina: retina, policy: "${params.agent}"}
    config: &collect {n: 5000, seed: 5800, width: 320, height: 200, scale: 0.35,
                      object: "primitives,random-train,awkward-train", label_centre: core,
                      randomise: [objects, colours, table, light, camera], table: procedural,
                      policy_fraction: 0.5, policy_noise_sigma: 0.1}
  shapes1:
    run: collect
    inputs: *collect_inputs
    config: {<<: *collect, seed: 5801}
  merged:
    run: merge
    out: shapes_cortical.h5
    inputs: {inputs: [shapes0, shapes1]}
  locator:
    run: train-vision
    out: resnet64cso_anyobject_core.h5
    inputs: {data: "${params.train_data}", init_from: "${params.zoo}"}
    config: {arch: resnet64_coord_spatial_offset, epochs: "${params.epochs}", lr: 0.002,
             lr_patience: 2, precision: bf16, num_threads: 1, cache_max_mb: 2048, seed: 0,
             checkpoint_minutes: 5}
  eval_core:
    run: evaluate-agent
    grid: [group]
    out: "eval_core_${grid.group}.h5"
    inputs: {agent: "${params.agent}", vision: locator}
    config: &bench {locator: vision, fixations: 25, width: 320, height: 200,
                    episodes: "${params.episodes}", steps: 5,
                    object: "${params.parts.${grid.group}}", label_centre: core}
  eval_zoo_box:
    run: evaluate-agent
    grid: [group]
    out: "eval_zoo_box_${grid.group}.h5"
    inputs: {agent: "${params.agent}", vision: "${params.zoo}"}
    config: {<<: *bench, label_centre: box}
  eval_zoo_core:
    run: evaluate-agent
    grid: [group]
    out: "eval_zoo_core_${grid.group}.h5"
    inputs: {agent: "${params.agent}", vision: "${params.zoo}"}
    config: *bench
