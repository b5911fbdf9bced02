# A mission event of the supervisor (bcov/<mission>/supervisor/events):
# lost, replanned, joined, command, finished, aborted, failed, spawn, ...
builtin_interfaces/Time stamp
string kind
string robot
string detail
int64 plan_seq
string[] robots
