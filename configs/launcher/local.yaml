# Where episodes run (evaluate.py): worker processes on this machine (docs/scaling.md).
name: local
# auto: one per core this process may use (its CPU affinity), never more than the episodes left; 1 runs them in the
# evaluate.py process itself, no worker process. Each worker builds one simulator and runs
# torch on `threads` threads; evaluate.py alone writes episodes.jsonl and summary.json.
workers: auto
