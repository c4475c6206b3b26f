# Line faults only: use with --faults configs/faults/flaky_line.yaml
drop_prob: 0.05       # each request, and each reply, is lost with this probability
corrupt_prob: 0.05    # one bit of a reply flipped
garbage_prob: 0.05    # 1-8 random bytes before a reply
delay_ms: 0           # extra latency of every reply
