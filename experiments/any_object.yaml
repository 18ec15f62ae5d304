# Any object (the paper's section V): a locator trained by domain randomisation, and the
# generalisation benchmark that measures it against the cube-only locator and the oracle.
#
# Makes the zoo's resnet64_retina_anyobject and the evaluations in results/anyobject/ (RESULTS.md
# "Any object"). The zoo model is the end of a chain of trainings, each starting from the one
# before on more data (the stages resnet64_coord -> ... -> anyobject below); the chain's
# training histories are shipped in results/anyobject/histories/ (each a model file without its
# weights), and each stage names its file as its reference. The benchmark runs the zoo's
# dynamics agent (table5.yaml makes it) with each locator, 100 episodes x 5 steps per row, the
# same episode seeds in every row.
#
# Not stages (no stage kind makes them; their scripts are in the git history): the probes
# results/anyobject/centre_probe.json (scripts/anyobject_centre_probe.py) and stereo_probe.json
# (scripts/anyobject_stereo_probe.py), and the pictures in docs/results/anyobject*.
# A stage that made a shipped file (its `reference`) writes its artifact at that file's path
# under out_dir, so the last stage (report) prints the RESULTS.md section from this run.
name: any_object
description: >
  A ResNet64 locator trained on domain-randomised scenes (objects, colours, table tops, light,
  camera height), tested on shapes, tables and colours it never saw.
out_dir: runs/any_object
params:
  # the label convention every shipped artifact was made with (collect, evaluate: the object's
  # bounding-box centre; none recorded means that, retinakit.sim.centre)
  label_centre: box
  width: 320
  height: 200
  scale: 0.35
  agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5
  randomise: [objects, colours, table, light, camera]
  # the cube-only locator of the benchmark's comparison (table5.yaml makes it)
  cube_only: model_cards/resnet64_retina/resnet64_retina.h5
  # how the any-object locator looks at each frame (evaluate --fixations, --stereo): each
  # value's evaluations go to results/anyobject/<value>/
  looks:
    anyobject_textured: {fixations: 9, stereo: 0.0}
    anyobject_textured_fix25: {fixations: 25, stereo: 0.0}
    anyobject_stereo: {fixations: 25, stereo: 0.075}
  colours:
    red: [1.0, 0.0, 0.0]
    green: [0.0, 1.0, 0.0]
    yellow: [1.0, 1.0, 0.0]
    white: [1.0, 1.0, 1.0]
    black: [0.1, 0.1, 0.1]
  # the image test sets (never trained on): collect settings of each
  tests:
    test_random_test: {seed: 30, object: random-test, randomise: [], table: default}
    test_random_test_tables: {seed: 31, object: random-test,
                              randomise: [colours, light, camera], table: test}
    test_cube: {seed: 32, object: cube, randomise: [], table: default}
    test_mesh_objects: {seed: 33, object: mesh-objects, randomise: [], table: default}
grid:
  looks: [anyobject_textured, anyobject_textured_fix25, anyobject_stereo]
  colour: [red, green, yellow, white, black]
  test: [test_random_test, test_random_test_tables, test_cube, test_mesh_objects]
stages:
  retina:
    run: retina-build
    config: {nodes: 8000, seed: 0, width: "${params.width}", height: "${params.height}"}

  # --- round 1: 30,000 random + 15,000 agent-guided randomised images; ResNet64 with
  # coordinate input channels (CoordConv) from scratch, then 20,000 more guided images ---
  random:
    run: collect
    inputs: {retina: retina}
    config: &capture {n: 30000, seed: 10, width: "${params.width}", height: "${params.height}",
                      workers: 2, scale: "${params.scale}", randomise: "${params.randomise}",
                      label_centre: "${params.label_centre}"}
  guided:
    run: collect
    inputs: {retina: retina, policy: "${params.agent}"}
    config: {<<: *capture, n: 15000, seed: 11, policy_fraction: 1.0}
  data1:
    run: merge
    inputs: {inputs: [random, guided]}
  resnet64_coord:
    run: train-vision
    out: results/anyobject/histories/resnet64_coord_scratch.h5
    inputs: {data: data1}
    config: &train {arch: resnet64_coord, epochs: 30, lr: 0.01, lr_patience: 4,
                    precision: bf16, seed: 0}
    reference: results/anyobject/histories/resnet64_coord_scratch.h5
  guided2:
    run: collect
    description: guided with more noise on the agent's actions (0.1)
    inputs: {retina: retina, policy: "${params.agent}"}
    config: {<<: *capture, n: 20000, seed: 12, policy_fraction: 1.0, policy_noise_sigma: 0.1}
  data2:
    run: merge
    inputs: {inputs: [data1, guided2]}
  resnet64_coord_finetuned:
    run: train-vision
    out: results/anyobject/histories/resnet64_coord_finetuned.h5
    inputs: {data: data2, init_from: resnet64_coord}
    config: {<<: *train, epochs: 10, lr: 0.001, lr_patience: 3}
    reference: results/anyobject/histories/resnet64_coord_finetuned.h5

  # --- round 2: a table texture generated for every episode (--table procedural) ---
  proc_random:
    run: collect
    inputs: {retina: retina}
    config: {<<: *capture, seed: 20, table: procedural}
  proc_guided:
    run: collect
    inputs: {retina: retina, policy: "${params.agent}"}
    config: {<<: *capture, n: 15000, seed: 21, table: procedural, policy_fraction: 1.0}
  proc_guided2:
    run: collect
    inputs: {retina: retina, policy: "${params.agent}"}
    config: {<<: *capture, n: 20000, seed: 22, table: procedural, policy_fraction: 1.0,
             policy_noise_sigma: 0.1}
  data3:
    run: merge
    inputs: {inputs: [data2, proc_random, proc_guided, proc_guided2]}
  resnet64_coord_procedural:
    run: train-vision
    out: results/anyobject/histories/resnet64_coord_procedural.h5
    inputs: {data: data3, init_from: resnet64_coord_finetuned}
    config: {<<: *train, epochs: 8, lr: 0.01, lr_patience: 2, cache_max_mb: 2048}
    reference: results/anyobject/histories/resnet64_coord_procedural.h5
  resnet64_coord_procedural_ft:
    run: train-vision
    out: results/anyobject/histories/resnet64_coord_procedural_ft.h5
    inputs: {data: data3, init_from: resnet64_coord_procedural}
    config: {<<: *train, epochs: 2, lr: 0.001, lr_patience: 2, cache_max_mb: 2048}
    reference: results/anyobject/histories/resnet64_coord_procedural_ft.h5

  # --- round 3: a spatial soft-argmax head on those convolutions, then offset votes ---
  resnet64_coord_spatial:
    run: train-vision
    out: results/anyobject/histories/resnet64_coord_spatial.h5
    inputs: {data: data3, init_from: resnet64_coord_procedural_ft}
    config: {<<: *train, arch: resnet64_coord_spatial, epochs: 5, lr: 0.01, lr_patience: 0,
             cache_max_mb: 2048}
    reference: results/anyobject/histories/resnet64_coord_spatial.h5
  resnet64_coord_spatial_ft:
    run: train-vision
    out: results/anyobject/histories/resnet64_coord_spatial_ft.h5
    inputs: {data: data3, init_from: resnet64_coord_spatial}
    config: {<<: *train, arch: resnet64_coord_spatial, epochs: 2, lr: 0.001, lr_patience: 2,
             cache_max_mb: 2048}
    reference: results/anyobject/histories/resnet64_coord_spatial_ft.h5
  votes:
    run: train-vision
    out: results/anyobject/histories/resnet64_coord_spatial_offset.h5
    inputs: {data: data3, init_from: resnet64_coord_spatial_ft}
    config: {<<: *train, arch: resnet64_coord_spatial_offset, epochs: 2, lr: 0.002,
             lr_patience: 2, cache_max_mb: 2048}
    reference: results/anyobject/histories/resnet64_coord_spatial_offset.h5

  # --- round 5 (the zoo's model): guided images under the default light, then 40,000 on a
  # generated texture every episode (--table textured); the votes model fine-tuned on all ---
  centre_guided:
    run: collect
    inputs: {retina: retina, policy: "${params.agent}"}
    config: {<<: *capture, n: 12000, seed: 23, randomise: [objects, colours, table, camera],
             table: procedural, policy_fraction: 1.0}
  data4:
    run: merge
    inputs: {inputs: [data3, centre_guided]}
  textured_random:
    run: collect
    inputs: {retina: retina}
    config: {<<: *capture, n: 20000, seed: 24, table: textured}
  textured_guided:
    run: collect
    inputs: {retina: retina, policy: "${params.agent}"}
    config: {<<: *capture, n: 20000, seed: 25, table: textured, policy_fraction: 1.0,
             policy_noise_sigma: 0.1}
  data5:
    run: merge
    inputs: {inputs: [data4, textured_random, textured_guided]}
  anyobject:
    run: train-vision
    inputs: {data: data5, init_from: votes}
    config: {<<: *train, arch: resnet64_coord_spatial_offset, epochs: 2, lr: 0.002,
             lr_patience: 2, cache_max_mb: 2048}
    # the same artifact (same id) as results/anyobject/histories/
    # resnet64_coord_spatial_offset_textured.h5
    reference: model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5

  # --- image tests: four sets never trained on, and the model's own held-out split ---
  test_set:
    run: collect
    grid: [test]
    out: "${grid.test}.h5"
    inputs: {retina: retina}
    config: {n: 2000, seed: "${params.tests.${grid.test}.seed}", width: "${params.width}",
             height: "${params.height}", workers: 2, scale: "${params.scale}",
             object: "${params.tests.${grid.test}.object}",
             randomise: "${params.tests.${grid.test}.randomise}",
             table: "${params.tests.${grid.test}.table}", label_centre: "${params.label_centre}"}
  vision_cube_only:
    run: evaluate-vision
    grid: [test]
    out: "results/anyobject/vision/cube_only_${grid.test}.h5"
    inputs: {model: model_cards/resnet64_retina/resnet64_retina.h5, data: test_set}
    reference: "results/anyobject/vision/cube_only_${grid.test}.h5"
  vision_anyobject:
    run: evaluate-vision
    grid: [test]
    out: "results/anyobject/vision/anyobject_textured_${grid.test}.h5"
    inputs: {model: anyobject, data: test_set}
    reference: "results/anyobject/vision/anyobject_textured_${grid.test}.h5"
  vision_heldout:
    run: evaluate-vision
    out: results/anyobject/vision/anyobject_textured_heldout.h5
    inputs: {model: anyobject, data: data5}
    reference: results/anyobject/vision/anyobject_textured_heldout.h5

  # --- the benchmark: the zoo's dynamics agent steered by each locator ---
  oracle:
    run: evaluate-agent
    out: results/anyobject/oracle/objects.h5
    inputs: {agent: "${params.agent}"}
    config: &episodes {locator: oracle, episodes: 100, steps: 5, seed: 2000000,
                       width: "${params.width}", height: "${params.height}",
                       object: "cube,primitives,random-train,random-test,duck,teddy",
                       label_centre: "${params.label_centre}"}
    reference: results/anyobject/oracle/objects.h5
  # the cube-only locator (table5.yaml's zoo resnet64_retina), one look per frame
  cube_only_objects:
    run: evaluate-agent
    description: shapes trained on (primitives, random-train) or not (random-test, duck,
      teddy) and the paper's cube, each in its own colours on the default table
    out: results/anyobject/cube_only/objects.h5
    inputs: &cube_only {agent: "${params.agent}", vision: "${params.cube_only}"}
    config: &vision {<<: *episodes, locator: vision}
    reference: results/anyobject/cube_only/objects.h5
  cube_only_tables:
    run: evaluate-agent
    description: table textures never trained on (the shipped test textures)
    out: results/anyobject/cube_only/tables.h5
    inputs: *cube_only
    config: &tables {<<: *vision, object: "cube,random-test", table: test}
    reference: results/anyobject/cube_only/tables.h5
  cube_only_cubes:
    run: evaluate-agent
    description: cubes of other colours
    grid: [colour]
    out: "results/anyobject/cube_only/cube_${grid.colour}.h5"
    inputs: *cube_only
    config: &cubes {<<: *vision, object: cube, colour: "${params.colours.${grid.colour}}"}
    reference: "results/anyobject/cube_only/cube_${grid.colour}.h5"
  cube_only_two_cubes:
    run: evaluate-agent
    description: a second (red) cube in view
    out: results/anyobject/cube_only/two_cubes.h5
    inputs: *cube_only
    config: &two_cubes {<<: *vision, object: cube, second_object: cube}
    reference: results/anyobject/cube_only/two_cubes.h5
  cube_only_two_objects:
    run: evaluate-agent
    out: results/anyobject/cube_only/two_objects.h5
    inputs: *cube_only
    config: &two_objects {<<: *vision, object: random-test, second_object: random-test}
    reference: results/anyobject/cube_only/two_objects.h5

  # the any-object locator as it is used: looking at each frame from several fixations, and
  # with a second wrist camera (params.looks)
  objects:
    run: evaluate-agent
    grid: [looks]
    out: "results/anyobject/${grid.looks}/objects.h5"
    inputs: &anyobject {agent: "${params.agent}", vision: anyobject}
    config: {<<: *vision, fixations: "${params.looks.${grid.looks}.fixations}",
             stereo: "${params.looks.${grid.looks}.stereo}"}
    reference: "results/anyobject/${grid.looks}/objects.h5"
  tables:
    run: evaluate-agent
    grid: [looks]
    out: "results/anyobject/${grid.looks}/tables.h5"
    inputs: *anyobject
    config: {<<: *tables, fixations: "${params.looks.${grid.looks}.fixations}",
             stereo: "${params.looks.${grid.looks}.stereo}"}
    reference: "results/anyobject/${grid.looks}/tables.h5"
  cubes:
    run: evaluate-agent
    grid: [looks, colour]
    out: "results/anyobject/${grid.looks}/cube_${grid.colour}.h5"
    inputs: *anyobject
    config: {<<: *cubes, fixations: "${params.looks.${grid.looks}.fixations}",
             stereo: "${params.looks.${grid.looks}.stereo}"}
    reference: "results/anyobject/${grid.looks}/cube_${grid.colour}.h5"
  two_cubes:
    run: evaluate-agent
    grid: [looks]
    out: "results/anyobject/${grid.looks}/two_cubes.h5"
    inputs: *anyobject
    config: {<<: *two_cubes, fixations: "${params.looks.${grid.looks}.fixations}",
             stereo: "${params.looks.${grid.looks}.stereo}"}
    reference: "results/anyobject/${grid.looks}/two_cubes.h5"
  two_objects:
    run: evaluate-agent
    grid: [looks]
    out: "results/anyobject/${grid.looks}/two_objects.h5"
    inputs: *anyobject
    config: {<<: *two_objects, fixations: "${params.looks.${grid.looks}.fixations}",
             stereo: "${params.looks.${grid.looks}.stereo}"}
    reference: "results/anyobject/${grid.looks}/two_objects.h5"

  # --- the zoo entry, its card from its image tests and the benchmark as it is used now ---
  resnet64_retina_anyobject:
    run: card
    inputs:
      artifact: anyobject
      # its image tests, and its benchmark as it is used (9 and 25 fixations, a second camera)
      evaluations: [vision_anyobject, vision_heldout, objects, tables]
    config:
      description: >-
        ResNet64-coord with a spatial soft-argmax head and offset votes
        (resnet64_coord_spatial_offset) on 8k-retina cortical images (320x200 camera, cortex x
        0.35), domain-randomised: objects, colours, tables (generated per episode), light,
        camera height; 182,000 random + guided images, 40,000 of them on a generated texture
        every episode. As a locator, use it with 25 fixations per frame (evaluate --locator
        vision --fixations 25: 25 retina passes and one batched forward per frame; --fixations 9
        costs a third), and on tables with object-like patterns (flecks, stripes) with a second
        wrist camera (--stereo 0.075: the table smoothed flat around what stands up from it; one
        more render per frame)

  # --- the section's tables in RESULTS.md, from the artifacts this run made (each at its
  # shipped path under out_dir) and the shipped files for the rest: into report.md
  # (-p stages.report.config.mode=write puts them into RESULTS.md and draws the figures)
  report:
    run: report
    inputs:
      after: [vision_cube_only, vision_anyobject, vision_heldout, oracle,
                     cube_only_objects, cube_only_tables, cube_only_cubes,
                     cube_only_two_cubes, cube_only_two_objects, objects, tables, cubes,
                     two_cubes, two_objects]
    config: {sections: [any_object], mode: print, from_run: "${out_dir}"}
