"""Which network a stack's DDS participants use: the loopback interface only (the default of
`padai stack up`), or every interface (`--network`, for nodes on several hosts).

Loopback only is a Fast DDS profile (`fastdds_loopback.xml`: UDP restricted to 127.0.0.1 by
an interface whitelist, plus shared memory, and no built-in transports), made the default
profile of every node through `FASTRTPS_DEFAULT_PROFILES_FILE`. `ROS_AUTOMATIC_DISCOVERY_RANGE`
is then `SYSTEM_DEFAULT`, since rmw_fastrtps replaces the profile's transports with its own
(bound to every interface) for `LOCALHOST`; discovery stays on the loopback interface through
the whitelist. A profile the user already names in `FASTRTPS_DEFAULT_PROFILES_FILE` is kept.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path

LOOPBACK_PROFILE = Path(__file__).with_name('fastdds_loopback.xml')
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def dds_environment(env: dict[str, str], network: bool) -> dict[str, str]:
    """`env` with the DDS settings of a run: loopback only unless `network` (then Fast DDS's
    own transports, and ROS's default discovery range unless `env` sets one)."""
    out = dict(env)
    if network:
        out.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
        return out
    if not any(out.get(name) for name in PROFILE_VARIABLES):
        for name in PROFILE_VARIABLES:
            out[name] = str(LOOPBACK_PROFILE)
    out['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    return out


def beyond_loopback(addresses) -> list[str]:
    """The local addresses (IP strings) that are neither loopback nor a multicast group (a
    socket bound to a group receives only on the interfaces that joined it: loopback here)."""
    out = []
    for ip in addresses:
        address = ipaddress.ip_address(ip)
        if not (address.is_loopback or address.is_multicast):
            out.append(ip)
    return out
