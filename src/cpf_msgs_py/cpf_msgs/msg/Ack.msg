# Lockstep: participant -> clock. Step k is done for this participant.

int64 step               # step index k acknowledged; -1 = "ready" (joined, before step 0)
string participant       # participant name (vehicle name or relay)
uint32 sent              # vehicle: packets it published at this step
string[] vehicles        # relay: vehicle names, the order of deliveries
uint32[] deliveries      # relay: packets it published for step k+1, per vehicle
