"""Benchmarks behind `python -m morpholander_jax bench`. `physics.py` times the full team step
(firmware cascade + levelling + MJX) against world count, with compile time apart, and the same
scene stepped by sequential C MuJoCo as the baseline; it also builds the hovering worlds and the
best-of-N timer the other two files use. `throughput.py` (`--env --train`) times the landing env
as brax trains it and the PPO trainer's sustained env steps/s, with compile time and peak device
memory. `profile.py` (`--profile`) splits a physics tick's time by timing the same scan with one
thing changed at a time: the bare `mjx.step`, contacts off, constraints off, one solver iteration.
"""
