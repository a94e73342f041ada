"""benchmarks: the honu-bench harness scoring units and learners on the plants."""
