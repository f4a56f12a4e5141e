# Several variants of one experiment config trained at once on one GPU, one process each with an
# equal share of the GPU's memory (at a few thousand worlds one run leaves most of the GPU idle),
# then each exported (every kept checkpoint as policy_<env steps>.npz, the best as policy.npz)
# and evaluated with the paper's protocol (all three experiments, 16 trials, no videos).
#   VARIANTS="base:env.reward.precision=0;prec:env.reward.precision=1" CONFIG=morpholander_jax/experiments/gpu.py \
#     END=580 EVAL_S=180 PACK=1 bash scripts/gpu/variants.sh
# (EVAL_S: the best checkpoint's export and protocol evaluation of two variants at once take
# 150-200 s on one H100 or H200; the other checkpoints are exported while time remains)
# Training stops EVAL_S seconds before END; each variant's folder is copied to $OUT/<name>/
# without its checkpoints (PACK=1: all of them in $OUT/results.tgz). RESUME=1 continues each
# variant's run from its newest checkpoint with its saved config (a later call on the same warm
# machine; only the names of VARIANTS are read then).
. scripts/gpu/common.sh
CONFIG=${CONFIG:-morpholander_jax/experiments/gpu.py}
EVAL_S=${EVAL_S:-150}
IFS=';' read -r -a variants <<< "${VARIANTS:?name:k=v k=v;name2:... }"
n=${#variants[@]}
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $n, 3))")
pids=()
for v in "${variants[@]}"; do
  name=${v%%:*}; sets=${v#*:}
  if [ -n "${RESUME:-}" ]; then
    args="--resume runs/variants/$name"  # the run's saved config: no --config, no --set
  else
    args="--config $CONFIG --out runs/variants/$name"
    for s in $sets; do args="$args --set $s"; done
  fi
  stamp "$name: train $args"
  END=$(( END - EVAL_S )) bounded "$PY" -m morpholander_jax train $args --no-progress > "$OUT/train-$name.log" 2>&1 &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
stamp "trained"
pids=()
for v in "${variants[@]}"; do
  name=${v%%:*}; run=runs/variants/$name
  (  # the best policy, its protocol, then the other checkpoints; PACK_S seconds stay for the packing
    export END=$(( END - ${PACK_S:-20} ))
    bounded "$PY" -m morpholander_jax export --run "$run" --out "$run/policy.npz" --no-onnx > "$OUT/export-$name.log" 2>&1
    bounded "$PY" -m morpholander_jax eval --policy "$run/policy.npz" --experiment all --trials 16 --no-video \
      --no-progress --out "$run/eval" > "$OUT/eval-$name.log" 2>&1
    export_checkpoints "$run"
  ) &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
stamp "evaluated"
mkdir -p "$OUT/variants"
for v in "${variants[@]}"; do
  (cd runs/variants && tar cf - --exclude=checkpoints --exclude=tensorboard "${v%%:*}") | tar xf - -C "$OUT/variants"
done
for v in "${variants[@]}"; do
  name=${v%%:*}
  { echo "## $name: ${v#*:}"; python3 scripts/gpu/curve.py "runs/variants/$name/metrics.jsonl"
    cat "runs/variants/$name/eval/results.md" 2>/dev/null; echo; } >> "$OUT/summary.md"
done
pack summary.md
stamp done
