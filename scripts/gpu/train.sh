# The shipped gpu experiment, stopped 30 s before END; the run folder is copied to $OUT/run and its
# best checkpoint exported there as policy.npz (readable without this machine's orbax/jax).
#   END=560 SETS="curriculum.hold_fraction=0 ppo.num_timesteps=20000000" bash scripts/gpu/train.sh
#   RESUME=1 RUN=runs/gpu bash scripts/gpu/train.sh      # continue it on the same machine
. scripts/gpu/common.sh
RUN=${RUN:-runs/gpu}
if [ "${RESUME:-0}" = 1 ]; then args="--resume $RUN"
else args="--config morpholander_jax/experiments/gpu.py --out $RUN$(set_args)"; fi
stamp "$PY -m morpholander_jax train $args"
END=$(( END - 30 )) bounded "$PY" -m morpholander_jax train $args --no-progress > "$OUT/train.log" 2>&1
stamp "train rc=$?"
mkdir -p "$OUT/run" && cp -r "$RUN/." "$OUT/run/"
bounded "$PY" -m morpholander_jax export --run "$RUN" --out "$OUT/run/policy.npz" --no-onnx > "$OUT/export.log" 2>&1
stamp "export rc=$?"
pack run/policy.npz run/metrics.jsonl
stamp done
