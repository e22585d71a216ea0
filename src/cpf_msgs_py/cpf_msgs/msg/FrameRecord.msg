# One frame on the acoustic channel and its fate at one addressee (a row of frames.csv).
# Times are sim times in seconds as float64 (exact: not header stamps); NaN where a field
# does not apply.

uint8 DELIVERED=0
uint8 COLLISION=1     # another transmitter's frame overlapped it at the receiver
uint8 HALF_DUPLEX=2   # the receiver was transmitting while it arrived
uint8 RANGE=3         # beyond the hard maximum range: it never arrives
uint8 SNR=4           # lost to bit errors at its SNR
uint8 BURST=5         # lost by the Gilbert-Elliott burst channel
uint8 QUEUE_DROP=6    # replaced in the sender's queue by a newer frame: never sent

int32 sender          # index of the sending vehicle
int32 receiver        # index of the addressee
uint8 kind            # CoordinationPacket DATA or ECHO
int64 sequence        # the packet's sequence (ECHO: of the acknowledged DATA)
int64 step            # lockstep step the packet was sent (queued) at
float64 t_send        # start of the transmission (s); NaN: never sent
float64 t_arrive      # end of the reception (s); NaN: never arrived
float64 distance      # sender at t_send to receiver at the arrival (m); NaN: never sent
float64 duration      # airtime (s)
float64 mac_wait      # time ready but held by the MAC: backoff or TDMA slot wait (s)
uint8 outcome         # one of the constants above
int64 decided         # the step whose close decided it (a delivery is due at decided + 1)
