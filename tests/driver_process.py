"""Simulated RMDS drivers of the prototype in a process of their own, on a udp_loopback
channel, until their standard input closes: the far end of the signal tests.

    python tests/driver_process.py CHANNEL
"""

import sys

from systems.hardware import rmds_addresses, simulated_drivers
from vdscsm_drake.params import SimulatedDrivers, load_params

if __name__ == "__main__":
    params = load_params()
    simulator = simulated_drivers(
        params,
        addresses=rmds_addresses(params),
        channel=sys.argv[1],
        interface="udp_loopback",
        config=SimulatedDrivers(reset_time_s=0.05, physics="quasi-static"),
        threaded=True,
    )
    print("ready", flush=True)
    sys.stdin.read()
    simulator.close()
