# The packets the relay delivers to one vehicle at one lockstep step (relay -> /<vehicle>/inbox).
# Published only when non-empty; the Step message announces how many packets it holds.

uint8[8] mac             # HMAC-SHA256 (run key), truncated: over the serialized fields after it
int64 step               # the step these packets are delivered at (each packet's own `step`
                         # is its send step)
CoordinationPacket[] packets   # in (sender, kind, sequence) order, each as its sender sent it
