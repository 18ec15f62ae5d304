name: demo
description: >
  The whole pipeline at a tiny scale, what `make demo` runs (minutes on 2 CPU cores): an 8k
  retina for 320x200 frames, 600 camera images, their cortical images (x0.35) and the
  plain-downscale baseline, a ResNet64 on each (4 epochs), a DDPG dynamics agent (3000 steps)
  evaluated with the oracle and with the ResNet as its locator, exports, zoo cards, the zoo's
  reference models side by side, and a replay video.
out_dir: runs/demo
params:
  seed: 0
  width: 320
  height: 200
  scale: 0.35
  epochs: 4
  # the zoo's reference models, by the paper's protocol with fewer episodes (RESULTS.md: 100)
  zoo_episodes: 30
stages:
  retina:
    run: retina-build
    config: {nodes: 8000, seed: "${params.seed}", width: "${params.width}",
             height: "${params.height}"}
  images:
    run: collect
    config: {n: 600, seed: "${params.seed}", width: "${params.width}",
             height: "${params.height}", workers: 2}
  cortical:
    run: convert
    inputs: {images: images, retina: retina}
    config: {scale: "${params.scale}"}
  retina_figure:
    run: retina-figure
    inputs: {retina: retina, image: images}
    out: figures/retina.png
    config: {index: 3, scale: "${params.scale}"}
  downscaled:
    run: convert
    description: the plain-downscale baseline, the cortical images' pixel size
    inputs: {images: images, like: cortical}
    config: {transform: downscale}
  vision:
    run: train-vision
    inputs: {data: cortical}
    config: {arch: resnet64, epochs: "${params.epochs}", seed: "${params.seed}"}
  vision_eval:
    run: evaluate-vision
    inputs: {model: vision, data: cortical}
    config: {figures: figures/vision}
  baseline:
    run: train-vision
    inputs: {data: downscaled}
    config: {arch: resnet64, epochs: "${params.epochs}", seed: "${params.seed}"}
  baseline_eval:
    run: evaluate-vision
    inputs: {model: baseline, data: downscaled}
    config: {figures: figures/baseline}
  agent:
    run: train-agent
    config: {state: dynamics, steps: 3000, seeds: ["${params.seed}"], eval_every: 1000,
             learning_starts: 500}
  agent_eval:
    run: evaluate-agent
    inputs: {agent: agent}
    config: {episodes: 100, steps: 5, video: figures/agent_episode.png}
  agent_vision_eval:
    run: evaluate-agent
    inputs: {agent: agent, vision: vision}
    config: {locator: vision, width: "${params.width}", height: "${params.height}",
             episodes: 20, steps: 5}
  export_vision:
    run: export
    inputs: {artifact: vision}
    out: exported
    config: {format: torchscript}
  export_agent:
    run: export
    inputs: {artifact: agent}
    out: exported
    config: {format: onnx}
  resnet64_retina:
    run: card
    inputs: {artifact: vision, evaluations: [vision_eval]}
    out: zoo
    config: {description: ResNet64 on cortical images}
  ddpg_dynamics:
    run: card
    inputs: {artifact: agent, evaluations: [agent_eval, agent_vision_eval]}
    out: zoo
    config: {description: "DDPG on [u, v, x, y]"}
  # The demo's models are tiny (minutes of training); the zoo's are the real results: its
  # dynamics agent with the oracle, the cube-only locator, and the any-object locator on shapes
  # it never saw (25 fixations per frame, as RESULTS.md has it), side by side.
  zoo_oracle:
    run: evaluate-agent
    inputs: {agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5}
    out: zoo_reference/oracle.h5
    config: {episodes: "${params.zoo_episodes}", steps: 5}
  zoo_cube_only:
    run: evaluate-agent
    inputs: {agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5,
             vision: model_cards/resnet64_retina/resnet64_retina.h5}
    out: zoo_reference/cube_only.h5
    config: {locator: vision, width: 320, height: 200, episodes: "${params.zoo_episodes}",
             steps: 5}
  zoo_anyobject_unseen:
    run: evaluate-agent
    inputs: {agent: model_cards/ddpg_dynamics/ddpg_dynamics.h5,
             vision: model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5}
    out: zoo_reference/anyobject_unseen.h5
    config: {locator: vision, width: 320, height: 200, object: random-test, fixations: 25,
             episodes: "${params.zoo_episodes}", steps: 5}
  # A browser-playable video (H.264) of the run's agent centring the target where the run's
  # own retina and ResNet locate it: camera, cortical and back-projected images, step by step.
  replay:
    run: evaluate-agent
    inputs: {agent: agent, vision: vision}
    out: replay_eval.h5
    config: {locator: vision, width: "${params.width}", height: "${params.height}",
             episodes: 2, steps: 5, video: replay.mp4, video_episodes: 2}
