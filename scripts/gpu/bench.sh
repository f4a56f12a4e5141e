# The performance benches (docs/performance.md), one process each so that each writes its bench.json before the next starts;
# all stop at END seconds. Results under $OUT/<name>/. ONLY="env prof16k" runs just those.
END=${END:-300}
ONLY=${ONLY:-prof16k env train4k train16k phys64k train1k}
. scripts/gpu/common.sh
b() {
  name=$1; shift
  case " $ONLY " in *" $name "*) ;; *) return 0 ;; esac
  [ "$(left)" -gt 25 ] || return 0
  bounded "$PY" -m morpholander_jax bench "$@" --out "$OUT/$name" > "$OUT/$name.log" 2>&1
  stamp "$name rc=$?"
}
# most wanted first: the profile, then env and PPO steps/s against world count
b prof16k --worlds 16384 --steps 100 --profile
b env --worlds 1024,4096,16384 --steps 100 --env
b train4k --worlds 4096 --steps 50 --train --train-steps 1
b train16k --worlds 16384 --steps 50 --train --train-steps 1
b phys64k --worlds 16384,65536 --steps 100
b train1k --worlds 1024 --steps 50 --train --train-steps 1
pack
stamp done
