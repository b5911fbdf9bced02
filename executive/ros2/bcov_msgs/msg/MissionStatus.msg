# The supervisor's mission status (bcov/<mission>/supervisor/status, 2 Hz).
builtin_interfaces/Time stamp
string mission
# running, paused, aborting, finished, aborted, failed
string phase
int64 plan_seq
uint32 required
uint32 inspected
# fraction of the required edges inspected, in [0, 1]
float64 coverage
RobotStatus[] robots
string[] uninspected_objects
string[] ignored
float64 elapsed
string message
