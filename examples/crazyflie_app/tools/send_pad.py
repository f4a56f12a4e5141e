"""Stream the pad's landing point to the morpholander Crazyflie app over the app channel.

    python examples/crazyflie_app/tools/send_pad.py --uri radio://0/80/2M/E7E7E7E7E7 --pad 0 0 0.162
    python examples/crazyflie_app/tools/send_pad.py --pad 0 0 0.162        # offline: print the packets

On a real link: take off with the high-level commander to --height, stream PAD_FOLLOW packets at
the policy's rate (50 Hz) for --seconds (the app flies the policy meanwhile), send PAD_STOP (the
app hands the commander back, holding the position) and land. The packet is the app's
`follower.h` format: uint8 command, float32 x, y, z, little endian. The point is the landing
point: the pad's top centre raised by the follower's half height (0.012 m in the simulated
Crazyflie); here a fixed one, in practice the pad's motion-capture position each tick.
"""
from __future__ import annotations

import argparse
import struct
import sys
import time

PAD_STOP, PAD_FOLLOW = 0, 1
_FORMAT = "<Bfff"
PACKET_SIZE = struct.calcsize(_FORMAT)  # 13, follower.h's PAD_PACKET_SIZE


def pad_packet(command: int, point=(0.0, 0.0, 0.0)) -> bytes:
    """One app channel packet: PAD_FOLLOW with the landing point (m, world frame), or PAD_STOP."""
    x, y, z = (float(v) for v in point)
    return struct.pack(_FORMAT, command, x, y, z)


def stream(send, pad_position, seconds: float, hz: float = 50.0, sleep=time.sleep) -> int:
    """Send PAD_FOLLOW with `pad_position()` every 1/hz s for `seconds`, then PAD_STOP; returns the
    number of PAD_FOLLOW packets."""
    n = round(seconds * hz)
    start = time.monotonic()
    for i in range(n):
        send(pad_packet(PAD_FOLLOW, pad_position()))
        sleep(max(0.0, start + (i + 1) / hz - time.monotonic()))
    send(pad_packet(PAD_STOP))
    return n


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uri", default=None, help="Crazyflie radio URI; omitted: print the packets, no radio")
    p.add_argument("--pad", type=float, nargs=3, default=(0.0, 0.0, 0.162), help="landing point (m, world frame)")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--height", type=float, default=0.5, help="take-off height (m) before the app takes over")
    args = p.parse_args(argv)
    if args.uri is None:
        print(pad_packet(PAD_FOLLOW, args.pad).hex(), pad_packet(PAD_STOP).hex())
        return 0
    import cflib.crtp  # only needed on the real link
    from cflib.crazyflie import Crazyflie
    from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

    cflib.crtp.init_drivers()
    with SyncCrazyflie(args.uri, cf=Crazyflie(rw_cache="./cache")) as scf:
        cf = scf.cf
        cf.high_level_commander.takeoff(args.height, 2.0)
        time.sleep(3.0)
        stream(cf.appchannel.send_packet, lambda: args.pad, args.seconds)
        time.sleep(0.5)  # the app has handed back: the high-level commander holds the position
        cf.high_level_commander.land(0.0, 3.0)
        time.sleep(3.5)
        cf.high_level_commander.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
