name: paper
description: >
  The paper's pipeline at its own scale, what `make paper` runs: the 50k retina (lens 926 px)
  for 1280x800 frames, 100k frames collected straight to cortical images (x0.7) with the
  plain-downscale baseline of the same frames beside them (300 GB raw frames are never kept),
  a ResNet64 on each (50 epochs), a DDPG dynamics agent (100k steps) evaluated by Table V's
  protocol with the oracle and with the ResNet as its locator, exports and zoo cards.
  `make paper-smoke` runs it at a toy size (-p params.n=30 ...), every stage included.
out_dir: runs/paper
params:
  seed: 0
  arch: resnet64
  width: 1280
  height: 800
  n: 100000
  scale: 0.7
  epochs: 50
  agent_steps: 100000
  eval_every: 5000
  learning_starts: 2000
  episodes: 100
  vision_episodes: 100
  # Stop a ResNet's training once converged: at the plateau that would take its learning rate
  # below min_lr (0: every epoch; e.g. 1e-4 after two drops from 0.01); epochs stays the bound.
  min_lr: 0
  # fp32 (the paper's), or bf16: mixed precision, ~2x faster on CPUs with AMX/AVX512-BF16.
  precision: fp32
stages:
  retina:
    run: retina-build
    config: {nodes: 50000, seed: "${params.seed}", width: "${params.width}",
             height: "${params.height}", lens_width: 926}
  cortical:
    run: collect
    description: frames straight through the retina, and their plain downscale beside them
    inputs: {retina: retina}
    config: {n: "${params.n}", seed: "${params.seed}", width: "${params.width}",
             height: "${params.height}", workers: 2, scale: "${params.scale}",
             also_downscale: true}
  vision:
    run: train-vision
    inputs: {data: cortical}
    config: {arch: "${params.arch}", epochs: "${params.epochs}", min_lr: "${params.min_lr}",
             seed: "${params.seed}", precision: "${params.precision}"}
  vision_eval:
    run: evaluate-vision
    inputs: {model: vision, data: cortical}
    config: {figures: figures/vision}
  baseline:
    run: train-vision
    inputs: {data: "cortical:downscale"}
    config: {arch: "${params.arch}", epochs: "${params.epochs}", min_lr: "${params.min_lr}",
             seed: "${params.seed}", precision: "${params.precision}"}
  baseline_eval:
    run: evaluate-vision
    inputs: {model: baseline, data: "cortical:downscale"}
    config: {figures: figures/baseline}
  agent:
    run: train-agent
    config: {state: dynamics, steps: "${params.agent_steps}", seeds: ["${params.seed}"],
             eval_every: "${params.eval_every}", learning_starts: "${params.learning_starts}"}
  agent_eval:
    run: evaluate-agent
    inputs: {agent: agent}
    config: {episodes: "${params.episodes}", steps: 5, video: figures/agent_episode.png}
  agent_vision_eval:
    run: evaluate-agent
    inputs: {agent: agent, vision: vision}
    config: {locator: vision, width: "${params.width}", height: "${params.height}",
             episodes: "${params.vision_episodes}", steps: 5}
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
