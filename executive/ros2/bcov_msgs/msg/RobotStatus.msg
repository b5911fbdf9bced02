# One robot in a MissionStatus.
string robot
string state
bool alive
int64 plan_seq
int64 edge
float64 remaining
uint32 assigned
uint32 done
float64 x
float64 y
