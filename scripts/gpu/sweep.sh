# The shipped sweep_gpu experiment, stopped at END seconds; then each trained member's policy is
# exported (about 10 s a member) and the sweep folder copied to $OUT/sweep. Members that finished
# training are only evaluated when the sweep is rerun (elsewhere too).
. scripts/gpu/common.sh
args="--config morpholander_jax/experiments/sweep_gpu.py --out runs/sweep_gpu$(set_args)"
stamp "$PY -m morpholander_jax sweep $args"
bounded "$PY" -m morpholander_jax sweep $args --no-progress > "$OUT/sweep.log" 2>&1
stamp "sweep rc=$?"
# each trained member's policy as a .npz too: readable elsewhere without this machine's orbax
for m in runs/sweep_gpu/members/*/; do
  [ -d "$m/checkpoints" ] && timeout 60 "$PY" -m morpholander_jax export --run "$m" --out "$m/policy.npz" --no-onnx --no-c > /dev/null 2>&1
done
stamp "members exported"
[ -d runs/sweep_gpu ] && mkdir -p "$OUT/sweep" && cp -r runs/sweep_gpu/. "$OUT/sweep/"
# packed: without the alone-trained members' checkpoints (timing only), so that the members can
# be evaluated elsewhere by rerunning the sweep on the unpacked folder
[ "${PACK:-0}" = 1 ] && rm -rf "$OUT"/sweep/members/*/alone/checkpoints
pack
stamp done
