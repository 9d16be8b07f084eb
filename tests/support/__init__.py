"""What the tests share besides helpers.py: probe scripts (real node processes that send on
purpose what a faulty peer would), hand-made model states, test hosts in network namespaces, and
the lock-step harness."""
