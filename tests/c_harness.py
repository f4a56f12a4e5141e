"""Compile and run the C exports on this machine with `cc -std=c99 -Wall -Wextra -Werror -O2 -lm`:
the policy (`export/c_source.py`) and the Crazyflie app's Delta s
(`examples/crazyflie_app/src/delta_s.c`), each behind a small main that reads float32 rows on
stdin and writes float32 rows on stdout."""
from __future__ import annotations

import pathlib
import shutil
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).parent.parent
APP_SRC = ROOT / "examples" / "crazyflie_app" / "src"
CC = shutil.which("cc")
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2"]
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler: `cc` is not on PATH")

_POLICY_MAIN = r"""#include <stdio.h>
#include "%s"
int main(void)
{
    float in[MORPHOLANDER_POLICY_OBS_SIZE], out[MORPHOLANDER_POLICY_ACTION_SIZE];
    while (fread(in, sizeof in, 1, stdin) == 1) {
        morpholander_policy(in, out);
        fwrite(out, sizeof out, 1, stdout);
    }
    return 0;
}
"""

# a row: restart flag (delta_s_init first when nonzero), target [3], own position [3], own velocity [3]
_DELTA_MAIN = r"""#include <stdio.h>
#include <stdlib.h>
#include "delta_s.h"
int main(int argc, char **argv)
{
    float row[10], out[9];
    delta_s_t d;
    const float hz = argc > 1 ? (float)atof(argv[1]) : 50.0f;
    delta_s_init(&d, hz);
    while (fread(row, sizeof row, 1, stdin) == 1) {
        if (row[0] != 0.0f)
            delta_s_init(&d, hz);
        delta_s_update(&d, row + 1, row + 4, row + 7, out);
        fwrite(out, sizeof out, 1, stdout);
    }
    return 0;
}
"""


# records of 40 bytes: uint32 kind, uint32 now_ms, 32 bytes. kind 0: an app channel packet (uint32
# length, then its bytes); kind 1: a tick with float32 pos [3], vel [3], answered by int32 action
# and float32 velocity set-point [3].
_FOLLOWER_MAIN = r"""#include <stdio.h>
#include <string.h>
#include "follower.h"
int main(void)
{
    unsigned char rec[40];
    follower_t f;
    follower_init(&f);
    while (fread(rec, sizeof rec, 1, stdin) == 1) {
        uint32_t kind, now, length;
        memcpy(&kind, rec, 4);
        memcpy(&now, rec + 4, 4);
        if (kind == 0) {
            memcpy(&length, rec + 8, 4);
            follower_packet(&f, rec + 12, length, now);
        } else {
            float state[6], sp[3];
            memcpy(state, rec + 8, sizeof state);
            const int32_t action = (int32_t)follower_tick(&f, now, state, state + 3, sp);
            fwrite(&action, sizeof action, 1, stdout);
            fwrite(sp, sizeof sp, 1, stdout);
        }
    }
    return 0;
}
"""


def write_policy_c(policy, path) -> tuple[pathlib.Path, pathlib.Path]:
    """The policy's .c at `path` and its .h beside it, as `export` writes them: (c path, h path)."""
    from morpholander_jax.export import c_source
    c_path, h_path = c_source.c_paths(path)
    c_source.write_c(*c_source.c_sources(policy, h_path.name), c_path, h_path)
    return c_path, h_path


def compile_c(sources: list[pathlib.Path], main: str, folder: pathlib.Path, name: str) -> pathlib.Path:
    """An executable of `sources` plus `main` (C text), built in `folder`; warnings fail it."""
    main_c = folder / f"{name}_main.c"
    main_c.write_text(main)
    exe = folder / name
    includes = sorted({f"-I{s.parent}" for s in sources})
    proc = subprocess.run([CC, *CFLAGS, *includes, str(main_c), *map(str, sources), "-lm", "-o", str(exe)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"cc failed:\n{proc.stderr}"
    return exe


def policy_exe(c_path: pathlib.Path) -> pathlib.Path:
    """The exported policy.c (its .h beside it) behind the stdin/stdout main."""
    return compile_c([c_path], _POLICY_MAIN % c_path.with_suffix(".h").name, c_path.parent, c_path.stem + "_run")


def run_policy(exe: pathlib.Path, obs: np.ndarray) -> np.ndarray:
    """obs [N, 9] -> velocity set-points [N, 3] from the C policy, float32."""
    obs = np.ascontiguousarray(obs, np.float32).reshape(-1, 9)
    out = subprocess.run([str(exe)], input=obs.tobytes(), capture_output=True, timeout=120, check=True).stdout
    return np.frombuffer(out, np.float32).reshape(len(obs), 3)


def delta_s_exe(folder: pathlib.Path) -> pathlib.Path:
    return compile_c([APP_SRC / "delta_s.c"], _DELTA_MAIN, folder, "delta_s_run")


def run_delta_s(exe: pathlib.Path, restart: np.ndarray, target: np.ndarray, pos: np.ndarray, vel: np.ndarray,
                hz: float) -> np.ndarray:
    """Rows of (restart [N], target, pos, vel [N, 3]) through delta_s_update -> Delta s [N, 9]."""
    rows = np.concatenate([np.asarray(restart, np.float32)[:, None], target, pos, vel], axis=1).astype(np.float32)
    out = subprocess.run([str(exe), repr(float(hz))], input=rows.tobytes(), capture_output=True, timeout=120,
                         check=True).stdout
    return np.frombuffer(out, np.float32).reshape(len(rows), 9)


def follower_exe(policy_c: pathlib.Path, folder: pathlib.Path) -> pathlib.Path:
    """The app's follower.c and delta_s.c with an exported policy.c, all copied into `folder`
    first: a policy.h that the app's Makefile copied into its src/ must not stand in for this one
    (a quoted include looks beside the including file first)."""
    for name in ("follower.c", "follower.h", "delta_s.c", "delta_s.h"):
        shutil.copy(APP_SRC / name, folder / name)
    for suffix in (".c", ".h"):
        if policy_c.with_suffix(suffix).resolve() != (folder / f"policy{suffix}").resolve():
            shutil.copy(policy_c.with_suffix(suffix), folder / f"policy{suffix}")
    return compile_c([folder / "follower.c", folder / "delta_s.c", folder / "policy.c"], _FOLLOWER_MAIN, folder,
                     "follower_run")


def packet_event(now_ms: int, data: bytes) -> bytes:
    assert len(data) <= 28
    return np.array([0, now_ms, len(data)], "<u4").tobytes() + data.ljust(28, b"\0")


def tick_event(now_ms: int, pos, vel) -> bytes:
    return np.array([1, now_ms], "<u4").tobytes() + np.concatenate([pos, vel]).astype("<f4").tobytes() + bytes(8)


def run_follower(exe: pathlib.Path, events: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """The events through follower_packet / follower_tick -> (action [ticks], set-point [ticks, 3])."""
    out = subprocess.run([str(exe)], input=b"".join(events), capture_output=True, timeout=120, check=True).stdout
    rows = np.frombuffer(out, np.dtype([("action", "<i4"), ("sp", "<f4", 3)]))
    return rows["action"].copy(), rows["sp"].copy()
