# Clock -> all: run state. DONE or ABORTED tells every node to shut down.

uint8 RUNNING=0          # the run is in progress
uint8 DONE=1             # the run reached t_final
uint8 ABORTED=2          # the run was stopped early (see reason)

uint8 state              # RUNNING, DONE or ABORTED
int64 last_step          # last step completed
string reason            # human-readable reason (empty when RUNNING or DONE)
