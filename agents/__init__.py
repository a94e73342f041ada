"""agents: HONU identification units and their learners (knows nothing of honu_gym)."""
