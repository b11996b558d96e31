# Progress of a tuning campaign, published after each iteration.
builtin_interfaces/Time stamp
string campaign_id
string mode                # feedback | feedforward | ripple
uint32 iteration
uint32 iterations_total
IterationRecord record
string state               # "running", "done", "failed", "cancelled"
string message
string bag_path
