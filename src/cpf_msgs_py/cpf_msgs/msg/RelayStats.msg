# Relay (communication medium) counters, cumulative since the start of the run.

std_msgs/Header header   # stamp = sim time of the step (rounded to ns)
int64 step               # lockstep step k
uint64 received          # packets received from vehicles
uint64 delivered         # packet deliveries published to receivers
uint64 lost              # deliveries dropped by the loss model
uint64 rejected          # packets rejected (not neighbours, malformed)
uint64 in_flight         # deliveries scheduled but not yet due
