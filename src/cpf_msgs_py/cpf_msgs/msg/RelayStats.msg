# Relay (communication medium) counters, cumulative since the start of the run.

std_msgs/Header header   # stamp = sim time of the step (rounded to ns)
int64 step               # the last lockstep step the relay closed (-1: none yet)
uint64 received          # packets received from vehicles
uint64 delivered         # packet deliveries published to receivers
uint64 lost              # deliveries dropped by the loss model
uint64 rejected          # packets rejected (not neighbours, malformed)
uint64 in_flight         # deliveries scheduled but not yet due
string[] waiting_for     # vehicles whose status (or announced packets) for step+1 the relay has
                         # been waiting for over a second; empty while the run flows
