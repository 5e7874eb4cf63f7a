#!/usr/bin/env bash
# The GPU benchmarks, one target per call of the device tool (results as JSON under $OUT):
#
#   bash experiments/gpu.sh allocation    # allocation solvers, float32/float64, batches up to 65536, with qpax
#   bash experiments/gpu.sh closed-loop   # the scripted closed loop, batches 1 to 65536, with MuJoCo C + NumPy
#   bash experiments/gpu.sh mission       # the 30 s teleoperated mission at 10,000 samples, with MuJoCo C + NumPy
#   bash experiments/gpu.sh tune          # one tuning step (gradient through the closed loop), batch 1024, 10 s window
#   bash experiments/gpu.sh calibration   # operators fitted to the feedback-off arm (about 8 min cold)
#   bash experiments/gpu.sh prediction    # the committed calibrated scenario's study, both arms
#   bash experiments/gpu.sh speed         # cooptele sweep against the benchmark at 10,000 missions, cold and warm
#   bash experiments/gpu.sh speed-xla     # the benchmark under XLA's command-buffer settings (10,000 x 10 s)
#   bash experiments/gpu.sh speed-100k    # cooptele sweep of 100,000 missions, cold (then speed-100k-warm)
#   bash experiments/gpu.sh speed-split   # what a mission's tick costs beyond a flight's, batch 50,000 x 5 s
#   bash experiments/gpu.sh profile       # where a tick's device time goes: one traced call of 10,000 missions x 0.2 s
#                                         # (BATCH=50000: the sweep's lanes), tables by source, name scope, HLO op and
#                                         # frame (experiments/profile_ops.py)
#   bash experiments/gpu.sh ab            # the 10,000 x 10 s benchmark at this tree, then with each .gpu/NAME.patch
#                                         # applied in turn (git diff HEAD BASE -- cooptele > .gpu/base.patch; carry .gpu)
#   bash experiments/gpu.sh ipm-loop      # the constrained allocator against the closed form in the loop, batch 10,000
#   bash experiments/gpu.sh tune-files    # cooptele tune on paper_offsets.yaml and mission.yaml, end to end;
#                                         # resumes from .gpu/tune_runs.tgz (carry .gpu) and writes it to $OUT
#
# Several targets in one call: bash experiments/gpu.sh allocation mission
# (the device tool brings back 8 files a call: end such a call with
#  cd "${OUT:-/tmp/out}" && tar czf results.tgz --remove-files -- *)
#
# The GPU image has jax with CUDA but no mujoco: fetch the wheels it lacks once on the
# development machine into .whl/ (scripts/gpu-wheels.sh .whl qpax==0.1.4) and carry .whl.
set -u
if [ "$#" -gt 1 ]; then
  for t in "$@"; do bash "$0" "$t"; done
  exit 0
fi
target=${1:?usage: gpu.sh allocation|closed-loop|mission|tune|tune-files|calibration|prediction|speed|speed-xla|speed-100k|speed-100k-warm|speed-split|profile|ab|ipm-loop}
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
{ [ -d /tmp/site/mujoco ] || python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir \
    --target /tmp/site .whl/*.whl; } && export PYTHONPATH=/tmp/site:$PWD || exit 1
export PYTHONUNBUFFERED=1 JAX_PLATFORMS=cuda XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu_$target.txt"
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())" | tee -a "$OUT/gpu_$target.txt"
# Each command's whole output also goes to $OUT/log_TARGET.txt, so a call cut short by its limit
# still says how far it got.
run() { local t=$1; shift; echo "== $*"; timeout "$t" "$@" 2>&1 | tr '\r' '\n' | tee -a "$OUT/log_$target.txt" | tail -60
        echo "rc=${PIPESTATUS[0]}"; }
# sweeps LIMIT FILE NAME RUN...: `cooptele sweep FILE` once per RUN (cold, warm), each run's wall
# time to $OUT/sweep_times_NAME.txt and its timing.json to $OUT/timing_NAME_RUN.json.
sweeps() { local t=$1 file=$2 name=$3; shift 3; local r s0
           for r in "$@"; do
             s0=$SECONDS; run "$t" python3 -m cooptele sweep "$file" --out "/tmp/s_${name}_$r" | tail -4
             echo "sweep $name $r: $((SECONDS - s0)) s wall" | tee -a "$OUT/sweep_times_$name.txt"
             [ -f "/tmp/s_${name}_$r/timing.json" ] && cp "/tmp/s_${name}_$r/timing.json" "$OUT/timing_${name}_$r.json"
           done; }
case "$target" in
  allocation)
    run 240 python3 -m experiments.bench_allocation --precision f32 --batches 8192 65536 --repeats 3 --interleave \
        --skip clarabel jaxopt_osqp --kernel pallas --out "$OUT/bench_allocation_gpu_f32.json"
    run 240 python3 -m experiments.bench_allocation --precision f64 --batches 1 1024 8192 65536 --skip clarabel \
        --out "$OUT/bench_allocation_gpu_f64.json" ;;
  closed-loop)
    run 300 python3 -m experiments.bench_closed_loop --mode flight --precision float32 --batches 1 1024 8192 65536 \
        --duration 2 --repeats 2 --baseline-samples 32 --out "$OUT/bench_closed_loop_gpu_flight.json" ;;
  mission)
    run 420 python3 -m experiments.bench_closed_loop --mode mission --config configs/mission.yaml --precision float32 \
        --batches 10000 --duration 30 --repeats 1 --baseline-samples 32 --out "$OUT/bench_closed_loop_gpu_mission.json" ;;
  tune)
    run 250 python3 -m experiments.bench_tune --tune configs/tune/paper_offsets.yaml --batches 1024 --window 10 --repeats 2 \
        --out "$OUT/bench_tune_gpu.json" ;;
  calibration)
    # The operator population and the slave's bandwidth fitted to the paper's feedback-off arm: a
    # coarse Sobol design of 128 candidates x 64 subjects, a fine one of 64 x 128 around its fit, the
    # same subjects (float32, as the GPU benchmarks; one compiled program of 8192 lanes). Cold on an
    # H100 it takes about 8 min; a call cut short resumes from /tmp/cal while the machine is warm.
    # Commit $OUT/mission_calibrated.yaml as configs/mission_calibrated.yaml, then run `prediction`.
    run 560 python3 -m experiments.calibrate_operators --config configs/mission.yaml --design 128 --subjects 64 \
        --refine 64 --refine-subjects 128 --chunk 8192 --lanes 8192 --set precision=float32 \
        --out /tmp/cal --scenario-out "$OUT/mission_calibrated.yaml"
    cp /tmp/cal/calibration.json /tmp/cal/design.csv "$OUT/" ;;
  prediction)
    # The committed calibrated scenario's study, nothing refitted: both arms of 4096 subjects (3 min).
    run 400 python3 -m cooptele study configs/mission_calibrated.yaml --subjects 4096 --chunk 8192 --lanes 8192 \
        --out /tmp/study
    cp /tmp/study/table.md /tmp/study/table.json /tmp/study/subjects.csv /tmp/study/study.png "$OUT/" ;;
  speed)
    # The CLI against the benchmark at 10,000 missions (30 s, float32, feedback on, ipm, every plant
    # effect on): the benchmark, then the sweep cold (empty compilation cache) and warm.
    export COOPTELE_CACHE_DIR=/tmp/cc_speed
    rm -rf "$COOPTELE_CACHE_DIR"
    run 150 python3 -m experiments.bench_closed_loop --mode mission --config configs/mission.yaml --precision float32 \
        --plant realistic --batches 10000 --duration 30 --repeats 1 --no-baseline --out "$OUT/bench_mission_10k.json"
    rm -rf "$COOPTELE_CACHE_DIR"
    sed 's/^samples: .*/samples: 10000/; s/^chunk: .*/chunk: 10000/; s/^lanes: .*/lanes: 10000/' \
        configs/sweeps/mission_100k.yaml > configs/sweeps/mission_10k_gpu.yaml
    sweeps 200 configs/sweeps/mission_10k_gpu.yaml 10k cold warm ;;
  speed-xla)
    # XLA's command buffers (CUDA graphs): the default set, with while loops and conditionals
    # recorded too, and none; the 10,000-mission benchmark at 10 s under each.
    for v in default while none; do
      case $v in
        default) f="" ;;
        while) f="--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL" ;;
        none) f="--xla_gpu_enable_command_buffer=" ;;
      esac
      XLA_FLAGS="$f" run 200 python3 -m experiments.bench_closed_loop --mode mission --config configs/mission.yaml \
          --precision float32 --plant realistic --batches 10000 --duration 10 --repeats 1 --no-baseline \
          --out "$OUT/bench_mission_10k_10s_cb_$v.json"
    done ;;
  speed-split)
    run 200 python3 -m experiments.bench_closed_loop --mode mission --config configs/mission.yaml --precision float32 \
        --plant ideal realistic --batches 50000 --duration 5 --repeats 1 --no-baseline --out "$OUT/bench_mission_50k_5s.json"
    run 200 python3 -m experiments.bench_closed_loop --mode flight --config configs/mission.yaml --precision float32 \
        --plant ideal realistic --batches 50000 --duration 5 --repeats 1 --no-baseline --out "$OUT/bench_flight_50k_5s.json" ;;
  profile)
    # Without command buffers (CUDA graphs), so that the trace sees each kernel (the run is about
    # 20 % slower without them: table "The command against the benchmark" in docs/performance.md).
    XLA_FLAGS="--xla_gpu_enable_command_buffer=" run 300 python3 -m experiments.bench_closed_loop --mode mission --config configs/mission.yaml --precision float32 \
        --plant realistic --batches "${BATCH:-10000}" --duration 0.2 --repeats 1 --no-baseline --profile /tmp/prof \
        --out "$OUT/bench_mission_profile_${BATCH:-10000}.json"
    for d in /tmp/prof/*/; do
      n=$(basename "$d")
      for b in source scope op frame; do
        python3 -m experiments.profile_ops "$d" --by "$b" --top 40 --json "/tmp/prof/${n}_$b.json" | tee -a "$OUT/profile_$n.txt"
      done
      # one archive: the device tool brings back a few files per call
      tar czf "$OUT/profile_$n.tgz" -C /tmp/prof "$n/program.hlo.txt" $(cd /tmp/prof && ls "${n}"_*.json)
    done ;;
  ab)
    bench() { run 200 python3 -m experiments.bench_closed_loop --mode mission --config configs/mission.yaml \
                  --precision float32 --plant realistic --batches 10000 --duration 10 --repeats 2 --no-baseline --out "$1"; }
    bench "$OUT/bench_mission_10k_10s_tree.json"
    for p in .gpu/*.patch; do
      patch -p1 -s < "$p" && bench "$OUT/bench_mission_10k_10s_$(basename "$p" .patch).json"
      patch -R -p1 -s < "$p"
    done ;;
  ipm-loop)
    run 300 python3 -m experiments.bench_ipm_loop --batches 10000 --duration 2 --repeats 2 --precision float32 \
        --out "$OUT/ipm_in_loop_gpu.json" ;;
  speed-100k)
    # The speed target, configs/sweeps/mission_100k.yaml, from an empty compilation cache. Each
    # run takes about 6 min on an H100, so the warm one is its own call on the same machine.
    export COOPTELE_CACHE_DIR=/tmp/cc_100k
    rm -rf "$COOPTELE_CACHE_DIR"
    sweeps 560 configs/sweeps/mission_100k.yaml 100k cold ;;
  speed-100k-warm)
    export COOPTELE_CACHE_DIR=/tmp/cc_100k  # the cache speed-100k left on this machine
    sweeps 560 configs/sweeps/mission_100k.yaml 100k warm ;;
  tune-files)
    # Each tune run checkpoints; a call cut short by its limit is continued by the next one
    # (the runs' folders travel as one archive: copy $OUT/tune_runs.tgz to .gpu/, carry .gpu).
    mkdir -p /tmp/tune
    [ -f .gpu/tune_runs.tgz ] && tar xzf .gpu/tune_runs.tgz -C /tmp/tune
    left=$(( ${DEADLINE:-560} - SECONDS ))
    for f in paper_offsets mission; do
      [ -f "/tmp/tune/$f/report.json" ] && continue
      left=$(( ${DEADLINE:-560} - SECONDS ))
      [ "$left" -gt 30 ] && run "$left" python3 -m cooptele tune "configs/tune/$f.yaml" --out "/tmp/tune/$f"
    done
    tar czf "$OUT/tune_runs.tgz" -C /tmp/tune . ;;
  *) echo "unknown target $target (allocation, closed-loop, mission, tune)"; exit 2 ;;
esac
