# Lockstep: a vehicle process -> relay, recorder. The statuses of step k of the process's
# vehicles, in one message: each piece is a whole serialized VehicleStatus exactly as its
# vehicle sealed it (its own tag, checked against its own key), so one forged piece is refused
# alone. data holds the pieces back to back; sizes[i] is the i-th piece's length in bytes.
# Unsigned itself: what it carries is each vehicle's (docs/interfaces.md, "StatusBatch").

uint32[] sizes
uint8[] data
