"""QoS profiles of the contract, built once and injected into every node."""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

#: configuration that a late joiner must still get: the last value, kept for it
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: lock-step control: reliable, and the latest message kept for a subscriber that matched late
#: (a leg that starts after the simulator published step 0 still gets it)
LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=16,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: visualisation and health: best effort would also do, reliable keeps bags complete
SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)

PROFILES = {"latched": LATCHED, "lockstep": LOCKSTEP, "sensor": SENSOR}
