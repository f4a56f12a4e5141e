# E's benches, one process each so that each writes its bench.json before the next starts;
# all stop at END seconds. Results under $OUT/<name>/.
END=${END:-300}
. scripts/gpu/common.sh
b() {
  name=$1; shift
  [ "$(left)" -gt 25 ] || return 0
  bounded "$PY" -m morpholander_jax bench "$@" --out "$OUT/$name" > "$OUT/$name.log" 2>&1
  stamp "$name rc=$?"
}
b phys16k --worlds 16384 --steps 100
b env4k --worlds 4096 --steps 100 --env
b train4k --worlds 4096 --steps 50 --train --train-steps 1
b phys64k --worlds 65536 --steps 50
b prof16k --worlds 16384 --steps 100 --profile
pack
stamp done
