"""QoS profiles of the contract, built once and injected into every node."""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from .config import LOCKSTEP_HISTORY

#: configuration that a late joiner must still get: the last value, kept for it
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def lockstep(depth: int = LOCKSTEP_HISTORY) -> QoSProfile:
    """Lock-step control: reliable, and the last ``depth`` messages kept, for a subscriber that
    matched late (a leg that starts after the simulator published step 0 still gets it) and for
    the repair of a message a subscriber that fell behind missed (Fast DDS can resend only what
    the publisher still keeps; see config.LockstepHistory)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: the lock-step profile of a node started on its own; a subscription asks for its reliability and
#: durability with a deeper queue (inbox)
LOCKSTEP = lockstep()
#: visualisation and health: best effort would also do, reliable keeps bags complete
SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)

PROFILES = {"latched": LATCHED, "lockstep": LOCKSTEP, "sensor": SENSOR}

#: the queue depth of every subscription to a latched or lock-step topic: deep enough that a burst
#: of messages from another publisher (a broken node, a replayed bag) cannot push the real
#: command or step out of the queue before the node has taken it; the publishers keep their depth
INBOX_DEPTH = 256


def inbox(profile: QoSProfile) -> QoSProfile:
    """``profile`` (reliability, durability: what matching depends on) with a deep queue."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(profile.depth, INBOX_DEPTH),
                      reliability=profile.reliability, durability=profile.durability)
