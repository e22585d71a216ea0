# The packets the relay delivers to one vehicle at one lockstep step (relay -> /<vehicle>/inbox).
# Published only when non-empty; the Step message announces how many packets it holds.

# Lockstep step at which these packets are delivered (the packets' own `step` is their send step)
int64 step
# Delivered packets, in (sender, kind, sequence) order
CoordinationPacket[] packets
