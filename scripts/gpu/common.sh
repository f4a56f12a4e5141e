# Sourced by the jobs in scripts/gpu/, run from the repo root. Either PY is an environment with
# the project installed (`make install GPU=1`, PY=.venv/bin/python), or, on an offline GPU
# machine whose image has jax but not mujoco, mujoco-mjx or brax, WHEELS names a folder of their
# wheels (docs/training.md has the `pip download` line) that are installed first. Sets
# PYTHONPATH, the XLA flags, `left` (seconds to the deadline END, counted from the job's start),
# `bounded CMD...` (CMD stopped at END, SIGINT then SIGKILL), `set_args` (SETS as --set options),
# `stamp` (a line in $OUT/job.txt), `export_checkpoints RUN` and `pack [FILE...]` (with PACK=1, $OUT's results as one
# results.tgz beside job.txt and copies of the FILEs named, paths under $OUT, for a job runner
# that copies back only a few files). Results go to $OUT (default runs/gpu_job); give each job
# of one command its own OUT folder.
T0=$(date +%s)
OUT=${OUT:-runs/gpu_job}
PY=${PY:-python3}
mkdir -p "$OUT"
if [ -n "${WHEELS:-}" ]; then
  "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site "$WHEELS"/*.whl || exit 1
  export PYTHONPATH=/tmp/site:$PWD
fi
# a persistent compilation cache in the machine's /tmp: a RESUME=1 job on the same machine reads
# the programs that the job before it compiled (docs/training.md)
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/jax_cache}
# shorter GPU compiles: no autotuning of the (small) matmuls; its effect is not yet measured
export XLA_FLAGS=${XLA_FLAGS:---xla_gpu_autotune_level=0}
END=${END:-560}
left() { local s=$(( END - ($(date +%s) - T0) )); echo $(( s > 1 ? s : 1 )); }
bounded() { timeout -s INT -k 15 "$(left)" "$@"; }
set_args() { for s in ${SETS:-}; do printf -- ' --set %s' "$s"; done; }
stamp() { echo "$* at $(( $(date +%s) - T0 )) s" >> "$OUT/job.txt"; }
# export_checkpoints RUN: every kept checkpoint of RUN as RUN/policy_<env steps>.npz (numpy:
# readable, and evaluable, without this machine's orbax and jax) while the deadline leaves
# time; each export is a process of about 10 s on a GPU image
export_checkpoints() {
  local run=$1 c step
  for c in "$run"/checkpoints/*/; do
    step=$(basename "$c")
    [ "$(left)" -gt 15 ] || break
    [[ "$step" =~ ^[0-9]+$ ]] && bounded "$PY" -m morpholander_jax export --run "$run" --checkpoint "$step" \
      --out "$run/policy_$step.npz" --no-onnx --no-c > /dev/null 2>&1
  done
}
pack() {
  [ "${PACK:-0}" = 1 ] || return 0
  tar czf /tmp/results.tgz -C "$OUT" --exclude=./job.txt . && mv /tmp/results.tgz "$OUT/results.tgz" || return 1
  local keep=(! -name job.txt ! -name results.tgz) f
  for f in "$@"; do [ -f "$OUT/$f" ] && cp "$OUT/$f" /tmp/; keep+=(! -name "$(basename "$f")"); done
  find "$OUT" -mindepth 1 -maxdepth 1 "${keep[@]}" -exec rm -rf {} +
  for f in "$@"; do [ -f "/tmp/$(basename "$f")" ] && mv "/tmp/$(basename "$f")" "$OUT/"; done
  stamp "packed"
}
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv || echo "no nvidia-smi"; } > "$OUT/job.txt" 2>&1
"$PY" -c "import jax; print('jax', jax.__version__, jax.devices())" >> "$OUT/job.txt" 2>&1
stamp "set up"
