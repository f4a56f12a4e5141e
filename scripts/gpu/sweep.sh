# experiments/sweep_gpu.py (D), stopped at END seconds; the sweep folder is copied to $OUT/sweep.
# Members that finished training are only evaluated when the sweep is rerun (elsewhere too).
. scripts/gpu/common.sh
args="--config experiments/sweep_gpu.py --out runs/sweep_gpu$(set_args)"
stamp "$PY -m morpholander_jax sweep $args"
bounded "$PY" -m morpholander_jax sweep $args --no-progress > "$OUT/sweep.log" 2>&1
stamp "sweep rc=$?"
[ -d runs/sweep_gpu ] && mkdir -p "$OUT/sweep" && cp -r runs/sweep_gpu/. "$OUT/sweep/"
stamp done
