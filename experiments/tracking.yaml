# Tracking a moving object: the zoo's dynamics agent (trained on static cubes only) in closed
# loop while the target moves between control steps, given the (u, v) of the oracle, of the
# cube-only ResNet64 or of the any-object locator, 3 episodes x 200 steps per row (the same
# seeds in every row), 320x200 camera. The loop is held at 25 Hz (40 ms of world time per
# step), or given the paper's one second per step (dt 1).
#
# Makes results/tracking/ (RESULTS.md "Tracking a moving object"). The loop's timing table
# (results/tracking/bench_loop.json) is `retinakit bench loop --steps 60 --json ...`, not a
# stage (no stage kind runs a benchmark).
# A stage that made a shipped file (its `reference`) writes its artifact at that file's path
# under out_dir, so the last stage (report) prints the RESULTS.md section from this run.
name: tracking
description: >
  The zoo's agent following a cube on a 5 cm circle at 1-10 cm/s, at 25 Hz and at the paper's
  1 Hz, with the oracle and the cube-only locator, and unseen shapes with the any-object one.
out_dir: runs/tracking
params:
  agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5
  cube_only: model_cards/resnet64_retina/resnet64_retina.h5
  anyobject: model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
  speeds: {"1": 0.01, "2": 0.02, "5": 0.05, "10": 0.1}
grid:
  cm: ["1", "2", "5", "10"]
stages:
  # --- a static cube: the agent's own centring error, the floor of every row ---
  oracle_static:
    run: track
    out: results/tracking/oracle_static.h5
    inputs: {agent: "${params.agent}"}
    config: &loop {locator: oracle, motion: static, rate: 25.0, episodes: 3, steps: 200,
                   width: 320, height: 200, seed: 2000000, radius: 0.05, acquire_steps: 5}
    reference: results/tracking/oracle_static.h5
  cube_only_static:
    run: track
    out: results/tracking/cube_only_static.h5
    inputs: &cube_only {agent: "${params.agent}", vision: "${params.cube_only}"}
    config: &vision {<<: *loop, locator: vision}
    reference: results/tracking/cube_only_static.h5

  # --- a cube circling at each speed, the loop at 25 Hz ---
  oracle_circle:
    run: track
    grid: [cm]
    out: "results/tracking/oracle_${grid.cm}cm.h5"
    inputs: {agent: "${params.agent}"}
    config: {<<: *loop, motion: circle, speed: "${params.speeds.${grid.cm}}"}
    reference: "results/tracking/oracle_${grid.cm}cm.h5"
  cube_only_circle:
    run: track
    grid: [cm]
    out: "results/tracking/cube_only_${grid.cm}cm.h5"
    inputs: *cube_only
    config: {<<: *vision, motion: circle, speed: "${params.speeds.${grid.cm}}"}
    reference: "results/tracking/cube_only_${grid.cm}cm.h5"

  # --- the same at the paper's 1 Hz: one second of world time per step ---
  oracle_1hz:
    run: track
    grid: [cm]
    out: "results/tracking/oracle_${grid.cm}cm_1hz.h5"
    inputs: {agent: "${params.agent}"}
    config: {<<: *loop, motion: circle, speed: "${params.speeds.${grid.cm}}", rate: null,
             dt: 1.0}
    reference: "results/tracking/oracle_${grid.cm}cm_1hz.h5"
  cube_only_1hz:
    run: track
    grid: [cm]
    out: "results/tracking/cube_only_${grid.cm}cm_1hz.h5"
    inputs: *cube_only
    config: {<<: *vision, motion: circle, speed: "${params.speeds.${grid.cm}}", rate: null,
             dt: 1.0}
    reference: "results/tracking/cube_only_${grid.cm}cm_1hz.h5"

  # --- the loop as fast as it runs, with a video ---
  cube_only_5cm_fast:
    run: track
    out: results/tracking/cube_only_5cm_fast.h5
    inputs: *cube_only
    config: {<<: *vision, motion: circle, speed: 0.05, rate: null, video: cube_only_5cm.mp4}
    reference: results/tracking/cube_only_5cm_fast.h5

  # --- unseen shapes (random-test) at 5 cm/s, 25 Hz ---
  oracle_random_test:
    run: track
    out: results/tracking/oracle_random_test_5cm.h5
    inputs: {agent: "${params.agent}"}
    config: &unseen {<<: *loop, motion: circle, speed: 0.05, object: random-test}
    reference: results/tracking/oracle_random_test_5cm.h5
  cube_only_random_test:
    run: track
    out: results/tracking/cube_only_random_test_5cm.h5
    inputs: *cube_only
    config: &unseen_vision {<<: *unseen, locator: vision}
    reference: results/tracking/cube_only_random_test_5cm.h5
  anyobject_random_test:
    run: track
    out: results/tracking/anyobject_random_test_5cm.h5
    inputs: &anyobject {agent: "${params.agent}", vision: "${params.anyobject}"}
    config: *unseen_vision
    reference: results/tracking/anyobject_random_test_5cm.h5
  anyobject_stereo_random_test:
    run: track
    description: with a second wrist camera (evaluate --stereo 0.075)
    out: results/tracking/anyobject_stereo_random_test_5cm.h5
    inputs: *anyobject
    config: {<<: *unseen_vision, stereo: 0.075}
    reference: results/tracking/anyobject_stereo_random_test_5cm.h5

  # --- the section's tables in RESULTS.md, from the artifacts this run made (each at its
  # shipped path under out_dir) and the shipped files for the rest: into report.md
  # (-p stages.report.config.mode=write puts them into RESULTS.md and draws the figures)
  report:
    run: report
    inputs:
      after: [oracle_static, cube_only_static, oracle_circle, cube_only_circle,
                     oracle_1hz, cube_only_1hz, cube_only_5cm_fast, oracle_random_test,
                     cube_only_random_test, anyobject_random_test,
                     anyobject_stereo_random_test]
    config: {sections: [tracking], mode: print, from_run: "${out_dir}"}
