# The shipped gpu experiment, stopped 30 s before END; the run folder is copied to $OUT/run without
# its checkpoints and TensorBoard logs (CHECKPOINTS=1: with them), so that $OUT holds 8 files, and
# its best checkpoint exported there as policy.npz (readable without this machine's orbax/jax).
# The checkpoints stay in $RUN on the machine for a RESUME=1 job.
#   END=560 SETS="curriculum.hold_fraction=0 ppo.num_timesteps=20000000" bash scripts/gpu/train.sh
#   RESUME=1 RUN=runs/gpu bash scripts/gpu/train.sh      # continue it on the same machine
. scripts/gpu/common.sh
RUN=${RUN:-runs/gpu}
if [ "${RESUME:-0}" = 1 ]; then args="--resume $RUN"
else args="--config morpholander_jax/experiments/gpu.py --out $RUN$(set_args)"; fi
stamp "$PY -m morpholander_jax train $args"
END=$(( END - 30 )) bounded "$PY" -m morpholander_jax train $args --no-progress > "$OUT/train.log" 2>&1
stamp "train rc=$?"
mkdir -p "$OUT/run"
if [ "${CHECKPOINTS:-0}" = 1 ]; then cp -r "$RUN/." "$OUT/run/"
else (cd "$RUN" && tar cf - --exclude=./checkpoints --exclude=./tensorboard .) | tar xf - -C "$OUT/run"; fi
bounded "$PY" -m morpholander_jax export --run "$RUN" --out "$OUT/run/policy.npz" --no-onnx --no-c > "$OUT/export.log" 2>&1
stamp "export rc=$?"
pack run/policy.npz run/metrics.jsonl
stamp done
