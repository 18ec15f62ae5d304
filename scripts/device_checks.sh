#!/usr/bin/env bash
# The checks that need a GPU (issues #17 and #18), as one short run for a session lent the
# device machine (about 5 minutes on an H100, start excluded):
#   - the CUDA tests of the retina (its CUDA path equals the CPU one);
#   - `bench retina` (the 50k retina, RGB 1280x800: CPU paths and CUDA at batch 1-256; #17's
#     target is >= 5000 frames/s batched on an H100);
#   - `bench vision` (ResNet64/128 training steps at the paper's cortical size, CPU and CUDA,
#     fp32 and bf16: what `make paper`'s training costs on a GPU, for the README).
# The device's Python holds torch, h5py, numpy, scipy, opencv, typer and rich, but not pybullet,
# SB3 or gymnasium, so nothing here renders. Figures go to $OUT (the device tool's folder that
# comes back), else runs/device/. Run it here first: on a CPU it runs the same checks, minus CUDA.
#   scripts/device_checks.sh
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/device}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
# DEVICE_PY, else this checkout's .venv, else python3 (the device's, which holds PyTorch).
PY=${DEVICE_PY:-$([ -x .venv/bin/python ] && echo .venv/bin/python || echo python3)}
# The CLI package from this checkout (pip installs cli/ as retinakit_cli; here nothing is
# installed), and the native retina path built for this machine's Python when it can be.
SITE=$(mktemp -d)
ln -s "$PWD/cli" "$SITE/retinakit_cli"
export PYTHONPATH="$PWD:$SITE${PYTHONPATH:+:$PYTHONPATH}"
$PY -c "import retinakit.retina.fast as f; assert f.available()" 2>/dev/null \
    || $PY setup.py -q build_ext --inplace > "$OUT/native_build.log" 2>&1 \
    || echo "native retina path not built (see native_build.log); the torch path is timed"
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>/dev/null \
    || echo "no nvidia-smi"; $PY -c "import torch; print('torch', torch.__version__, \
'cuda', torch.cuda.is_available() and torch.cuda.get_device_name(0))"; } | tee "$OUT/machine.txt"
status=0
$PY -m pytest -q -p no:cacheprovider tests/test_retina.py tests/test_retina_fast.py -k cuda \
    -rs 2>&1 | tee "$OUT/tests_cuda.log" || status=1
$PY -m retinakit_cli.main bench retina --json "$OUT/bench_retina.json" 2>&1 \
    | tee "$OUT/bench_retina.log" || status=1
$PY -m retinakit_cli.main bench vision --steps ${VISION_STEPS:-20} --precision fp32 \
    --precision bf16 --json "$OUT/bench_vision.json" 2>&1 | tee "$OUT/bench_vision.log" || status=1
echo "figures in $OUT"
exit $status
